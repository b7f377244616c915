"""Who may put what on the stack's bus: the router's access-control list, from the stack file.

Every link to a secured router is a mutual-TLS link with a certificate of the stack's CA
(:mod:`deploy.keys`); the router's ACL (Zenoh's ``access_control``, subjects by certificate
common name, ``default_permission = "deny"``) then allows, per role:

* **robot**: the keys the robot-side services of the stack publish (derived from each
  service's code: its ``publisher(topics.X)`` declarations, or the stack file's
  ``publishes``), their health and liveliness, and the runtime's low-level keys: ``clock``,
  ``clock/**``, ``lockstep/**``. Low-level (``go2/**``), clock, lockstep and sim keys are the
  robot's alone: a stack placing a workstation service that publishes one is refused.
* **workstation**: the keys the workstation-side services publish (the planner's and
  teleop's), ``mission/**``, their health and liveliness. On one machine (profile sim, in
  lockstep or ``--realtime``) also ``lockstep/join`` and ``lockstep/done``, which every
  follower of the sim clock puts; in the LAN split (profiles robot / workstation, on the
  wall clock) it gets no lockstep key.
* **operator**: an operator's console: ``teleop/command`` and ``mission/stop`` (its stop button).
* **monitor**: nothing: it only subscribes.

Every role may subscribe to, and receive, every key of the robot (``tandem/<robot>/**``). A
certificate the CA signed but that is not in the router's key directory matches no subject:
the router denies it everything (deleting a certificate there and restarting revokes it).
"""

from __future__ import annotations

import ast
import importlib.util
import ipaddress
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from shared_msgs import topics
from shared_msgs.errors import TandemError

from .keys import ROLES, Identity, KeyDir
from .stack import ServiceSpec, Stack

__all__ = [
    "AclError",
    "ROBOT_ONLY",
    "RolePolicy",
    "declared_publishes",
    "role_policy",
    "access_control",
    "router_zenoh_config",
    "client_zenoh_config",
    "endpoint_is_loopback",
    "insecure_reason",
    "role_table",
]

ROBOT_ONLY = ("go2/**", "clock", "clock/**", "lockstep/**", "sim/**")  # keys only the robot's services put
WORKSTATION_GRANTS = ("mission/**",)  # besides what its services publish
OPERATOR_GRANTS = (topics.TELEOP_COMMAND.name, topics.MISSION_STOP.name)  # joystick and stop button
LOCKSTEP_KEYS = (topics.LOCKSTEP_JOIN.name, topics.LOCKSTEP_DONE.name)
_SUBSCRIBE = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query"]
# what the router may send a client: data, tokens, replies, and the subscribers' declarations (a
# client's publisher only sends once it has heard of a matching subscriber)
_RECEIVE = ["put", "delete", "liveliness_token", "reply", "declare_subscriber", "declare_liveliness_subscriber"]
SECURE_PROTOCOLS = ("tls",)
LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe")


class AclError(TandemError, ValueError):
    """A stack whose keys cannot be derived or break the role rules; the message names the service."""


# ---- what each service publishes -----------------------------------------------------------


def _module_files(module: str) -> list[Path]:
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        return []
    if spec.submodule_search_locations:
        return sorted(Path(p) for loc in spec.submodule_search_locations for p in Path(loc).glob("*.py"))
    return [Path(spec.origin)]


def declared_publishes(module: str) -> tuple[tuple[str, ...], list[str]]:
    """(keys, unresolved): the topics a service's code declares with ``publisher(topics.X)``.

    Read from the source (the module, or the top-level files of its package), not imported.
    ``unresolved`` lists the ``publisher(...)`` calls whose topic is not a ``topics`` constant.
    """
    keys: set[str] = set()
    unresolved: list[str] = []
    for path in _module_files(module):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
                continue
            if node.func.attr != "publisher" or not node.args:
                continue
            arg = node.args[0]
            t = getattr(topics, arg.attr, None) if isinstance(arg, ast.Attribute) else None
            if (
                isinstance(arg, ast.Attribute)
                and isinstance(arg.value, ast.Name)
                and arg.value.id == "topics"
                and isinstance(t, topics.Topic)
            ):
                keys.add(t.name)
            else:
                unresolved.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return tuple(sorted(keys)), unresolved


def service_publishes(spec: ServiceSpec) -> tuple[str, ...]:
    """The keys (relative to ``tandem/<robot>/``) the service's own code publishes."""
    if spec.publishes is not None:
        return tuple(spec.publishes)
    keys, unresolved = declared_publishes(spec.module)
    if unresolved:
        raise AclError(
            f"service {spec.name}: cannot derive the keys it publishes from {spec.module} "
            f"({'; '.join(unresolved)}): list them in the stack file, publishes = [...]"
        )
    return keys


_BY_NAME = {t.name: t.rate_hz for t in topics.ALL}  # nominal rate of each topic [Hz]


def _relative(key: str) -> str:
    """``tandem/<robot>/x/y`` -> ``x/y``."""
    return key.split("/", 2)[2]


def _covers(pattern: str, key: str) -> bool:
    """Whether a relative key expression with a trailing ``/**`` (or none) includes ``key``."""
    if pattern.endswith("/**"):
        base = pattern[:-3]
        return key == base or key.startswith(base + "/")
    return pattern == key


# ---- the role policy ------------------------------------------------------------------------


@dataclass(frozen=True)
class RolePolicy:
    """Per role: the keys it may put and the liveliness tokens it may declare (relative keys)."""

    put: dict[str, tuple[str, ...]]
    tokens: dict[str, tuple[str, ...]]


def role_policy(stack: Stack, profile: str = "sim", kinematic: bool = False) -> RolePolicy:
    """The put rights of each role for a run of ``stack`` (see the module docstring).

    ``profile`` sim: both roles' services run on this machine and follow the sim clock (they
    put the lockstep keys); robot / workstation: the LAN split on the wall clock. The ACL
    covers every service of the stack (both base modes), not only this run's.
    """
    put: dict[str, set[str]] = {r: set() for r in ROLES}
    tokens: dict[str, set[str]] = {r: set() for r in ROLES}
    for spec in stack.services:
        role = spec.host
        own = service_publishes(spec)
        if role != "robot":
            bad = [k for k in own if any(_covers(p, k) for p in ROBOT_ONLY)]
            if bad:
                raise AclError(
                    f"service {spec.name} (host {role}) publishes {', '.join(bad)}: low-level, clock, lockstep "
                    f'and sim keys are the robot\'s alone (move it to host = "robot")'
                )
        put[role].update(own)
        put[role].add(_relative(topics.health_key("R", spec.name)))
        tokens[role].add(_relative(topics.liveliness_key("R", spec.name)))
        if spec.clock_master:
            put[role].update((topics.CLOCK.name, "clock/**"))
            # the per-rate copies of its 500 Hz streams (Node.publisher(rate_copies=True))
            put[role].update(f"{k}/hz/**" for k in own if _BY_NAME.get(k, 0.0) >= topics.CLOCK.rate_hz)
        if role == "robot" or profile == "sim":
            put[role].update(LOCKSTEP_KEYS)
    put["robot"].update(LOCKSTEP_KEYS)
    put["workstation"].update(WORKSTATION_GRANTS)
    put["operator"].update(OPERATOR_GRANTS)
    # a key a wider pattern of the same role covers is redundant
    out = {}
    for r, ks in put.items():
        out[r] = tuple(sorted(k for k in ks if not any(p != k and _covers(p, k) for p in ks)))
    return RolePolicy(out, {r: tuple(sorted(v)) for r, v in tokens.items()})


def may_put(policy: RolePolicy, role: str, key: str) -> bool:
    return any(_covers(p, key) for p in policy.put[role])


def access_control(policy: RolePolicy, common_names: dict[str, list[str]], robot: str) -> dict[str, Any]:
    """Zenoh's ``access_control`` section: deny by default, the policy's rights by certificate common name."""
    pre = f"{topics.PREFIX}/{robot}/"
    rules: list[dict[str, Any]] = [
        {
            "id": "subscribe",
            "messages": _SUBSCRIBE,
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [pre + "**"],
        },
        {"id": "receive", "messages": _RECEIVE, "flows": ["egress"], "permission": "allow", "key_exprs": [pre + "**"]},
    ]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for role in ROLES:
        cns = common_names.get(role, [])
        if not cns:
            continue
        subjects.append({"id": role, "cert_common_names": list(cns)})
        granted = ["subscribe", "receive"]
        if policy.put[role]:
            rules.append(
                {
                    "id": f"{role}_put",
                    "messages": ["put", "delete"],
                    "flows": ["ingress"],
                    "permission": "allow",
                    "key_exprs": [pre + k for k in policy.put[role]],
                }
            )
            granted.append(f"{role}_put")
        if policy.tokens[role]:
            rules.append(
                {
                    "id": f"{role}_alive",
                    "messages": ["liveliness_token"],
                    "flows": ["ingress"],
                    "permission": "allow",
                    "key_exprs": [pre + k for k in policy.tokens[role]],
                }
            )
            granted.append(f"{role}_alive")
        policies.append({"id": role, "rules": granted, "subjects": [role]})
    if not subjects:
        raise AclError("the key directory holds no certificate: nobody could use the router")
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


# ---- endpoints --------------------------------------------------------------------------------


def _host(ep: str) -> str:
    body = ep.split("/", 1)[1] if "/" in ep else ep
    body = body.split("#", 1)[0].split("?", 1)[0]
    host = body.rpartition(":")[0] if ":" in body else body
    return host.strip("[]")


def endpoint_is_loopback(ep: str) -> bool:
    """Whether a Zenoh endpoint only reaches this machine (loopback address, or a local socket)."""
    proto = ep.split("/", 1)[0]
    if proto in LOCAL_PROTOCOLS:
        return True
    host = _host(ep)
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def insecure_reason(ep: str) -> str:
    """Why ``ep`` is not acceptable without ``--insecure`` ("" when it is)."""
    proto = ep.split("/", 1)[0]
    if proto in SECURE_PROTOCOLS or endpoint_is_loopback(ep):
        return ""
    return (
        f"{ep} is plain {proto} beyond loopback: anyone who reaches it could put commands on the robot's bus "
        f"(cmd_vel, clock, mission stop, low_cmd) with no authentication. Use tls/{ep.split('/', 1)[1]} "
        f"(mutual TLS and the access-control list; keys: tandem keys init), or say --insecure"
    )


def is_tls(ep: str) -> bool:
    return ep.split("/", 1)[0] == "tls"


# ---- Zenoh configs ----------------------------------------------------------------------------


def _tls_connect(keys: KeyDir, ident: Identity) -> dict[str, Any]:
    return {
        "root_ca_certificate": str(keys.ca_cert),
        "enable_mtls": True,
        "connect_private_key": str(ident.key),
        "connect_certificate": str(ident.cert),
        "verify_name_on_connect": True,
    }


def router_zenoh_config(
    listen: list[str], keys: KeyDir | None, acl: dict[str, Any] | None, server: Identity | None = None
) -> dict[str, Any]:
    """The router's config: listening on ``listen``; with ``keys``, mutual TLS as ``server`` and ``acl``."""
    conf: dict[str, Any] = {"mode": "router", "listen": {"endpoints": list(listen)}}
    conf["scouting"] = {"multicast": {"enabled": False}}
    if keys is not None:
        ident = server or keys.usable("robot")
        conf["transport"] = {
            "link": {
                "tls": {
                    "root_ca_certificate": str(keys.ca_cert),
                    "listen_private_key": str(ident.key),
                    "listen_certificate": str(ident.cert),
                    "enable_mtls": True,
                }
            }
        }
    if acl is not None:
        conf["access_control"] = acl
    return conf


def client_zenoh_config(connect: list[str], keys: KeyDir | None, ident: Identity | None) -> dict[str, Any]:
    """A service's (client mode) config: ``connect``; with ``keys``, mutual TLS as ``ident``."""
    conf: dict[str, Any] = {"mode": "client", "connect": {"endpoints": list(connect)}}
    conf["scouting"] = {"multicast": {"enabled": False}}
    if keys is not None and ident is not None:
        conf["transport"] = {"link": {"tls": _tls_connect(keys, ident)}}
    return conf


def write_config(path: Path, conf: dict[str, Any]) -> Path:
    """A config as JSON (valid JSON5, what ``zenoh.Config.from_file`` reads)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(conf, indent=2) + "\n")
    return path


# ---- the table in docs/security.md ------------------------------------------------------------


def role_table(policy: RolePolicy) -> str:
    """Markdown: what each role may put and declare (docs/security.md holds it; a test compares)."""
    lines = ["| role | may put (under `tandem/<robot>/`) | liveliness tokens |", "|---|---|---|"]
    for role in ROLES:
        put = ", ".join(f"`{k}`" for k in policy.put[role]) or "nothing (subscribes only)"
        tok = ", ".join(f"`{k}`" for k in policy.tokens[role]) or "none"
        lines.append(f"| {role} | {put} | {tok} |")
    return "\n".join(lines)
