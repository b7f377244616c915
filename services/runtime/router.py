"""The stack's Zenoh router: a router-mode Zenoh session (the same Rust router as zenohd).

``python -m services.runtime.router --listen tcp/127.0.0.1:7447``. On a LAN the robot runs
it listening on its LAN address, and the workstation's services ``--connect`` to it.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading

import zenoh

from .cli import setup_logging

__all__ = ["main", "router_config"]


def router_config(listen: list[str], config_file: str = "") -> zenoh.Config:
    """Router mode listening on ``listen``, multicast scouting off; or ``config_file`` as is."""

    conf: zenoh.Config
    if config_file:
        conf = zenoh.Config.from_file(config_file)
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"router"')
        conf.insert_json5("listen/endpoints", json.dumps(listen))
        conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def _loopback_or_tls(ep: str) -> bool:
    """A tls/ endpoint, a local socket, or a loopback address (what needs no --insecure)."""
    import ipaddress

    proto, _, body = ep.partition("/")
    if proto in ("tls", "unixsock-stream", "unixpipe"):
        return True
    host = body.split("#", 1)[0].rpartition(":")[0].strip("[]")
    try:
        return host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m services.runtime.router", description="Run the Zenoh router of a Tandem stack."
    )
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="endpoint to listen on, repeatable (default tcp/127.0.0.1:7447)",
    )
    p.add_argument("--zenoh-config", default="", help="router JSON5 config file (TLS, auth, ACL)")
    p.add_argument(
        "--insecure", action="store_true", help="allow a --listen endpoint that is neither loopback nor tls/"
    )
    p.add_argument("--log-level", default="INFO")
    a = p.parse_args(argv)
    setup_logging("router", a.log_level)
    log = logging.getLogger("router")
    listen = a.listen or ["tcp/127.0.0.1:7447"]
    plain = [ep for ep in listen if not a.zenoh_config and not _loopback_or_tls(ep)]
    if plain and not a.insecure:
        log.error(
            "refusing to listen on %s: plain and beyond loopback, anyone who reaches it could command the robot "
            "(use tandem up --listen tls/..., docs/security.md, or --insecure)",
            ", ".join(plain),
        )
        return 2
    try:
        session = zenoh.open(router_config(listen, a.zenoh_config))
    except zenoh.ZError as exc:
        log.error("cannot start the router on %s: %s", a.zenoh_config or ", ".join(listen), exc)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    where = f"the endpoints of {a.zenoh_config}" if a.zenoh_config else ", ".join(listen)
    log.info("router %s listening on %s", session.zid(), where)
    print("ROUTER READY", flush=True)
    stop.wait()
    session.close()  # type: ignore[no-untyped-call]
    log.info("router stopped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
