"""How ``tandem up`` joins the bus: plain loopback, mutual TLS with the ACL, or the user's config.

* A loopback endpoint (``tcp/127.0.0.1:7447``, the default): no keys, as before.
* A ``tls/...`` endpoint: the router listens with mutual TLS and the access-control list
  generated from the stack file (:mod:`deploy.acl`); every service connects with its role's
  certificate (its ``host`` in the stack file), ``tandem up``'s own monitor session with the
  monitor's. The configs are written to ``<run_dir>/zenoh/``.
* A plain endpoint beyond loopback (``tcp/0.0.0.0:7447``): refused, with the reason, unless
  ``--insecure``.
* ``--zenoh-config FILE`` (services and monitor) and ``--router-zenoh-config FILE`` (router):
  used as they are; their endpoints are checked the same way.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from shared_msgs.errors import TandemError

from .acl import (
    AclError,
    access_control,
    client_zenoh_config,
    insecure_reason,
    is_tls,
    role_policy,
    router_zenoh_config,
    write_config,
)
from .keys import DEFAULT_NAME, Identity, KeyDir, KeysError, default_key_dir
from .stack import Stack

if TYPE_CHECKING:
    import zenoh

__all__ = ["BusError", "BusOptions", "BusPlan", "plan_bus", "local_endpoint"]


class BusError(TandemError, ValueError):
    """The bus cannot be set up as asked (insecure endpoint, missing keys, bad config)."""


@dataclass
class BusOptions:
    insecure: bool = False  # allow plain endpoints beyond loopback
    keys_dir: str = ""  # key directory ("" = $TANDEM_KEYS or ~/.config/tandem/keys)
    key_name: str = DEFAULT_NAME  # which certificate of each role to use
    zenoh_config: str = ""  # services' and monitor's Zenoh config, as is
    router_zenoh_config: str = ""  # the router's Zenoh config, as is


@dataclass
class BusPlan:
    """What the launcher passes to the router, the services and its own session."""

    router_args: list[str] = field(default_factory=list)
    service_args: dict[str, list[str]] = field(default_factory=dict)  # by role
    monitor_file: str = ""  # "" = plain client to the endpoint
    endpoint: str = ""
    secure: bool = False
    warnings: list[str] = field(default_factory=list)

    def args_for(self, role: str) -> list[str]:
        return self.service_args.get(role, ["--connect", self.endpoint])

    def monitor_config(self, robot: str) -> zenoh.Config:
        import zenoh

        from services.runtime import RuntimeConfig, zenoh_config

        if self.monitor_file:
            conf: zenoh.Config = zenoh.Config.from_file(self.monitor_file)
            return conf
        return zenoh_config(RuntimeConfig(robot=robot, connect=[self.endpoint], zenoh_mode="client"))


def local_endpoint(listen: str) -> str:
    """The endpoint this machine's services connect to for a router listening on ``listen``.

    An unspecified address (``0.0.0.0``, ``[::]``) becomes ``127.0.0.1``: it is what the
    router's certificate names (a specific address must be in it: ``keys init --host``).
    """
    proto, _, body = listen.partition("/")
    host, _, port = body.rpartition(":")
    if host in ("0.0.0.0", "[::]", "::", ""):
        return f"{proto}/127.0.0.1:{port}"
    return listen


def _file_endpoints(path: str, key: str) -> list[str]:
    import zenoh

    if not Path(path).is_file():
        raise BusError(f"Zenoh config {path!r} not found")
    try:
        raw: Any = json.loads(zenoh.Config.from_file(path).get_json(key))
    except (zenoh.ZError, ValueError) as exc:
        raise BusError(f"Zenoh config {path!r}: {exc}") from None
    if isinstance(raw, dict):  # mode-dependent defaults
        raw = [ep for v in raw.values() if isinstance(v, list) for ep in v]
    return [str(ep) for ep in (raw or [])]


def _check(endpoints: list[str], opts: BusOptions, what: str, warnings: list[str]) -> None:
    for ep in endpoints:
        why = insecure_reason(ep)
        if not why:
            continue
        if not opts.insecure:
            raise BusError(f"{what}: {why}")
        warnings.append(f"--insecure: {what} {ep} is plain and unauthenticated; anyone on the network can command")


def plan_bus(
    stack: Stack,
    profile: str,
    listen: str,
    connect: str,
    robot: str,
    out_dir: Path,
    opts: BusOptions,
    roles: list[str],
    zenoh_mode: str = "client",
) -> BusPlan:
    """The bus for one ``tandem up``: configs written to ``out_dir``; :class:`BusError` when refused.

    ``roles``: the roles of the services this run starts (their hosts).
    """
    plan = BusPlan()
    keys = KeyDir(opts.keys_dir or default_key_dir())
    runs_router = profile in ("sim", "robot")
    plan.endpoint = local_endpoint(listen) if runs_router else connect
    try:
        if runs_router:
            if opts.router_zenoh_config:
                _check(_file_endpoints(opts.router_zenoh_config, "listen/endpoints"), opts, "router", plan.warnings)
                plan.router_args = ["--zenoh-config", opts.router_zenoh_config]
            elif is_tls(listen):
                server = keys.usable("robot", opts.key_name)
                acl = access_control(role_policy(stack, profile), keys.common_names(), robot)
                conf = router_zenoh_config([listen], keys, acl, server)
                path = write_config(out_dir / "router.json5", conf)
                plan.router_args = ["--zenoh-config", str(path)]
                plan.secure = True
            else:
                _check([listen], opts, "--listen", plan.warnings)
                plan.router_args = ["--listen", listen] + (["--insecure"] if opts.insecure else [])
        else:
            _check([connect], opts, "--connect", plan.warnings)
        if opts.zenoh_config:
            _check(_file_endpoints(opts.zenoh_config, "connect/endpoints"), opts, "--zenoh-config", plan.warnings)
            plan.service_args = {r: ["--zenoh-config", opts.zenoh_config] for r in roles}
            plan.monitor_file = opts.zenoh_config
        elif is_tls(plan.endpoint):
            if zenoh_mode != "client":
                raise BusError(
                    "--zenoh-mode peer over TLS: peers link directly, past the router's access-control list; "
                    "use client mode"
                )
            for role in roles:
                path = write_config(
                    out_dir / f"{role}.json5",
                    client_zenoh_config([plan.endpoint], keys, keys.usable(role, opts.key_name)),
                )
                plan.service_args[role] = ["--zenoh-config", str(path)]
            mon = _monitor_identity(keys, opts.key_name, roles)
            plan.monitor_file = str(
                write_config(out_dir / "monitor.json5", client_zenoh_config([plan.endpoint], keys, mon))
            )
            plan.secure = True
    except (KeysError, AclError) as exc:
        raise BusError(str(exc)) from None
    return plan


def _monitor_identity(keys: KeyDir, name: str, roles: list[str]) -> Identity:
    """The monitor's certificate; without one on this machine, the first service role's."""
    try:
        return keys.usable("monitor", name)
    except KeysError:
        if not roles:
            raise
        return keys.usable(roles[0], name)
