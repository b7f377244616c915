"""The stack's keys: a certificate authority and one certificate per role (``tandem keys``).

Zenoh's mutual TLS authenticates every link to the router with a certificate signed by the
stack's own CA; the router's access-control list (:mod:`deploy.acl`) then decides what each
link may put by the certificate's common name. A certificate says its role twice: in the
organisational unit and in the common name ``<name>.<role>`` (the ACL matches the common
name; the CA's signature is what makes both trustworthy).

Layout of a key directory (files ``0600``, directories ``0700``)::

    ca.pem                 the CA certificate: every machine of the stack needs it
    ca.key                 the CA private key: only where certificates are made (never copy it)
    <role>/<name>.pem      a certificate (role robot, workstation, operator or monitor)
    <role>/<name>.key      its private key: only on the machine that uses it

Keys are ECDSA P-256; the CA is valid for 10 years, a certificate for 5. A robot
certificate is also the router's server certificate, so it names the hosts the router is
reached at (``localhost``, ``127.0.0.1``, ``::1`` and every ``--host``): clients verify it.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import re
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from shared_msgs.errors import TandemError

__all__ = [
    "ROLES",
    "DEFAULT_NAME",
    "KeysError",
    "Identity",
    "KeyDir",
    "init_keys",
    "add_identity",
    "default_key_dir",
]

ROLES = ("robot", "workstation", "operator", "monitor")
DEFAULT_NAME = "main"  # the name of the certificate ``keys init`` makes for each role
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "::1")
_NAME_RE = re.compile(r"^[a-z0-9][a-z0-9-]{0,62}$")
_CA_DAYS = 3650
_CERT_DAYS = 1826


class KeysError(TandemError, ValueError):
    """A bad key directory, role, name or certificate; the message names it."""


@dataclass(frozen=True)
class Identity:
    """One certificate of a key directory."""

    role: str
    name: str
    cert: Path
    key: Path

    @property
    def common_name(self) -> str:
        return common_name(self.role, self.name)


def common_name(role: str, name: str) -> str:
    return f"{name}.{role}"


def default_key_dir() -> Path:
    """``$TANDEM_KEYS``, else ``~/.config/tandem/keys``."""
    env = os.environ.get("TANDEM_KEYS", "")
    return Path(env) if env else Path.home() / ".config" / "tandem" / "keys"


def _check_role_name(role: str, name: str) -> None:
    if role not in ROLES:
        raise KeysError(f"role {role!r} is not one of {', '.join(ROLES)}")
    if not _NAME_RE.match(name):
        raise KeysError(f"name {name!r}: use 1-63 lower-case letters, digits and '-', starting with a letter or digit")


def _write_private(path: Path, data: bytes) -> None:
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def _san(hosts: list[str]) -> list[x509.GeneralName]:
    out: list[x509.GeneralName] = []
    for h in hosts:
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            if not re.match(r"^[A-Za-z0-9.-]{1,253}$", h):
                raise KeysError(f"host {h!r} is neither an IP address nor a DNS name") from None
            out.append(x509.DNSName(h))
    return out


class KeyDir:
    """A key directory (see the module docstring)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    @property
    def ca_cert(self) -> Path:
        return self.path / "ca.pem"

    @property
    def ca_key(self) -> Path:
        return self.path / "ca.key"

    def identity(self, role: str, name: str = DEFAULT_NAME) -> Identity:
        _check_role_name(role, name)
        return Identity(role, name, self.path / role / f"{name}.pem", self.path / role / f"{name}.key")

    def usable(self, role: str, name: str = DEFAULT_NAME) -> Identity:
        """The identity, checked: CA and certificate present, signed by this CA, of this role, and its key."""
        ident = self.identity(role, name)
        for p, what in ((self.ca_cert, "CA certificate"), (ident.cert, "certificate"), (ident.key, "private key")):
            if not p.is_file():
                raise KeysError(
                    f"{what} {p} not found (make keys with `tandem keys init --dir {self.path}`, more with "
                    f"`tandem keys add {role} {name} --dir {self.path}`, and copy ca.pem and {role}/{name}.* "
                    f"to this machine)"
                )
        got = self._verified_role(ident.cert)
        if got != (role, name):
            raise KeysError(f"{ident.cert}: certificate is for {got[1]}.{got[0]}, not {name}.{role}")
        return ident

    def _ca(self) -> x509.Certificate:
        if not self.ca_cert.is_file():
            raise KeysError(
                f"CA certificate {self.ca_cert} not found (make one with `tandem keys init --dir {self.path}`)"
            )
        return x509.load_pem_x509_certificate(self.ca_cert.read_bytes())

    def _verified_role(self, cert_path: Path) -> tuple[str, str]:
        """(role, name) of a certificate this CA signed; :class:`KeysError` otherwise."""
        try:
            cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
        except ValueError as exc:
            raise KeysError(f"{cert_path}: not a PEM certificate ({exc})") from None
        try:
            cert.verify_directly_issued_by(self._ca())
        except (ValueError, TypeError, InvalidSignature):
            raise KeysError(f"{cert_path}: not signed by the CA {self.ca_cert}") from None
        ou = cert.subject.get_attributes_for_oid(NameOID.ORGANIZATIONAL_UNIT_NAME)
        cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
        role = str(ou[0].value) if ou else ""
        name = str(cn[0].value).rsplit(".", 1)[0] if cn else ""
        if role not in ROLES or not cn or cn[0].value != common_name(role, name):
            raise KeysError(f"{cert_path}: subject {cert.subject.rfc4514_string()} names no Tandem role")
        return role, name

    def common_names(self) -> dict[str, list[str]]:
        """Every certificate's common name by role: the certificates this CA signed in this directory."""
        out: dict[str, list[str]] = {r: [] for r in ROLES}
        for role in ROLES:
            for pem in sorted((self.path / role).glob("*.pem")):
                got_role, name = self._verified_role(pem)
                if got_role != role:
                    raise KeysError(f"{pem}: a {got_role} certificate in the {role} directory")
                out[role].append(common_name(role, name))
        return out


def init_keys(path: str | Path, hosts: list[str] | None = None, force: bool = False) -> list[Identity]:
    """A new CA and one certificate per role (name :data:`DEFAULT_NAME`) in ``path``.

    Refuses to overwrite an existing CA unless ``force`` (every certificate it signed would
    stop working). ``hosts``: the robot's addresses for its (the router's) certificate.
    """
    kd = KeyDir(path)
    if kd.ca_key.exists() and not force:
        raise KeysError(f"{kd.ca_key} exists: a new CA would invalidate every certificate it signed (use --force)")
    kd.path.mkdir(mode=0o700, parents=True, exist_ok=True)
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name(
        [x509.NameAttribute(NameOID.ORGANIZATION_NAME, "tandem"), x509.NameAttribute(NameOID.COMMON_NAME, "tandem CA")]
    )
    now = datetime.datetime.now(datetime.timezone.utc)
    ski = x509.SubjectKeyIdentifier.from_public_key(key.public_key())
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=_CA_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(ski, critical=False)
        .sign(key, hashes.SHA256())
    )
    _write_private(kd.ca_key, _key_pem(key))
    kd.ca_cert.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return [add_identity(kd.path, role, DEFAULT_NAME, hosts if role == "robot" else None, force=True) for role in ROLES]


def add_identity(
    path: str | Path, role: str, name: str, hosts: list[str] | None = None, force: bool = False
) -> Identity:
    """A new certificate ``<name>.<role>`` signed by the CA of ``path``.

    ``hosts`` (robot role): addresses the router is reached at, besides localhost.
    """
    _check_role_name(role, name)
    kd = KeyDir(path)
    if not kd.ca_key.is_file():
        raise KeysError(f"CA key {kd.ca_key} not found: certificates are made where `tandem keys init` ran")
    ident = kd.identity(role, name)
    if ident.cert.exists() and not force:
        raise KeysError(f"{ident.cert} exists (pick another name, or --force to replace it)")
    if hosts and role != "robot":
        raise KeysError(f"--host is for robot certificates (the router's), not {role}")
    ca_cert = kd._ca()
    ca_key = serialization.load_pem_private_key(kd.ca_key.read_bytes(), password=None)
    if not isinstance(ca_key, ec.EllipticCurvePrivateKey):
        raise KeysError(f"{kd.ca_key}: not an EC private key")
    key = ec.generate_private_key(ec.SECP256R1())
    cn = common_name(role, name)
    names = [cn] + (list(LOOPBACK_HOSTS) + list(hosts or []) if role == "robot" else [])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (
        x509.CertificateBuilder()
        .subject_name(
            x509.Name(
                [
                    x509.NameAttribute(NameOID.ORGANIZATION_NAME, "tandem"),
                    x509.NameAttribute(NameOID.ORGANIZATIONAL_UNIT_NAME, role),
                    x509.NameAttribute(NameOID.COMMON_NAME, cn),
                ]
            )
        )
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=_CERT_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.SubjectAlternativeName(_san(list(dict.fromkeys(names)))), critical=False)
        .add_extension(
            x509.ExtendedKeyUsage([x509.oid.ExtendedKeyUsageOID.SERVER_AUTH, x509.oid.ExtendedKeyUsageOID.CLIENT_AUTH]),
            critical=False,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
            critical=False,
        )
        .sign(ca_key, hashes.SHA256())
    )
    _write_private(ident.key, _key_pem(key))
    ident.cert.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return ident
