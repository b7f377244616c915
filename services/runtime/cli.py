"""CLI helpers: every service's ``python -m services.<name>`` goes through :func:`service_main`.

The fields of the service's config dataclass become flags (``--field-name``; nested
dataclasses as ``--outer-inner``), ``--config FILE.toml`` reads the same keys from a file
(flags win), and the runtime flags (``--connect``, ``--zenoh-config``, ``--robot``,
``--realtime`` / ``--clock``) are added. The config actually used is logged at start.
SIGINT and SIGTERM stop the node cleanly: exit 0, no traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import signal
import sys
import typing
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import Any, Literal, get_args, get_origin

from shared_msgs.errors import TandemError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .config import RuntimeConfig, RuntimeConfigError
from .node import Node

__all__ = [
    "service_main",
    "NodeFactory",
    "add_runtime_args",
    "runtime_from_args",
    "setup_logging",
    "ConfigError",
    "config_from_mapping",
    "add_config_args",
    "config_from_args",
]


class ConfigError(TandemError, ValueError):
    """A bad value for a service config key; the message names the key."""


def setup_logging(name: str, level: str = "INFO") -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper(), logging.INFO),
        format=f"%(asctime)s %(levelname)-7s [{name}] %(name)s: %(message)s",
        stream=sys.stderr,
        force=True,
    )


def add_runtime_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("stack / Zenoh")
    g.add_argument("--robot", default="go2", help="robot name: keys live under tandem/<robot>/ (default go2)")
    g.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh router endpoint, repeatable (default tcp/127.0.0.1:7447)",
    )
    g.add_argument(
        "--zenoh-config",
        default="",
        metavar="FILE",
        help="Zenoh JSON5 config file (TLS, authentication, access control); overrides --connect",
    )
    g.add_argument(
        "--zenoh-mode",
        default="client",
        choices=["peer", "client"],
        help="client (default): everything through the router, exact lockstep; peer: direct links",
    )
    g.add_argument(
        "--clock",
        default="lockstep",
        choices=["lockstep", "follow", "wall"],
        help="lockstep: follow the sim clock with logical execution time (default); "
        "follow: follow the sim clock in real time; wall: pace on the wall clock (hardware)",
    )
    g.add_argument("--realtime", action="store_true", help="shorthand for --clock follow")
    g.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING, ERROR")
    g.add_argument(
        "--expect",
        default="",
        metavar="A,B",
        help=(
            "clock master only: services whose joins tick 0 waits for "
            "(lockstep: and the barrier; real time: at most --join-timeout)"
        ),
    )
    g.add_argument(
        "--duration",
        type=float,
        default=0.0,
        metavar="S",
        help="clock master only: stop after S seconds of stack time (0 = until stopped)",
    )


def runtime_from_args(a: argparse.Namespace, **overrides: Any) -> RuntimeConfig:
    rt = RuntimeConfig(
        robot=a.robot,
        connect=a.connect or RuntimeConfig().connect,
        zenoh_config=a.zenoh_config,
        zenoh_mode=a.zenoh_mode,
        clock="follow" if a.realtime and a.clock == "lockstep" else a.clock,
        log_level=a.log_level,
        expect=[e for e in a.expect.split(",") if e],
        duration_s=a.duration,
    )
    for k, v in overrides.items():
        setattr(rt, k, v)
    rt.validate()
    return rt


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-").rstrip("-")


def _is_config_class(t: Any) -> bool:
    """A nested config dataclass (its fields become ``--outer-inner`` flags)."""
    return isinstance(t, type) and dataclasses.is_dataclass(t)


def _iter_fields(cls: type, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field[Any], Any]]:
    """(flattened name, field, type) of every leaf field of a config dataclass."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        t = hints[f.name]
        if _is_config_class(t):
            yield from _iter_fields(t, prefix + f.name + "_")
        else:
            yield prefix + f.name, f, t


def _parse_value(t: Any, raw: Any, key: str) -> Any:
    origin = get_origin(t)
    try:
        if origin is Literal:
            choices = get_args(t)
            if raw not in choices:
                raise ConfigError(f"{key}: {raw!r} is not one of {', '.join(map(str, choices))}")
            return raw
        if t is bool:
            if isinstance(raw, bool):
                return raw
            if str(raw).lower() in ("1", "true", "yes", "on"):
                return True
            if str(raw).lower() in ("0", "false", "no", "off"):
                return False
            raise ConfigError(f"{key}: expected true or false, got {raw!r}")
        if t in (int, float, str):
            if t is not str and isinstance(raw, bool):
                raise ConfigError(f"{key}: expected {t.__name__}, got {raw!r}")
            v = t(raw)
            if t is float and v != v:
                raise ConfigError(f"{key}: NaN is not allowed")
            return v
        if origin in (tuple, list):
            args = [a for a in get_args(t) if a is not Ellipsis] or [float]
            if isinstance(raw, str):
                raw = [x for x in raw.replace(",", " ").split()]
            if not isinstance(raw, (list, tuple)):
                raise ConfigError(f"{key}: expected a list, got {raw!r}")
            if origin is tuple and Ellipsis not in get_args(t) and len(get_args(t)) != len(raw):
                raise ConfigError(f"{key}: expected {len(get_args(t))} values, got {len(raw)}")
            elem = args[0]
            vals = [
                _parse_value(args[i] if origin is tuple and i < len(args) else elem, x, key) for i, x in enumerate(raw)
            ]
            return tuple(vals) if origin is tuple else vals
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{key}: cannot read {raw!r} as {getattr(t, '__name__', t)}") from None
    return raw


def _field_comments(cls: type, prefix: str = "", out: dict[str, str] | None = None) -> dict[str, str]:
    """Trailing ``# comments`` of a config dataclass's fields, used as their --help."""
    import inspect
    import re

    out = {} if out is None else out
    try:
        src = inspect.getsource(cls)
    except (OSError, TypeError):
        src = ""
    for m in re.finditer(r"^\s+(\w+)\s*:[^#\n]*#\s*(.+)$", src, re.M):
        out.setdefault(prefix + m.group(1), m.group(2).strip())
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if _is_config_class(hints[f.name]):
            _field_comments(hints[f.name], prefix + f.name + "_", out)
    return out


def add_config_args(p: argparse.ArgumentParser, cfg_cls: type) -> None:
    g = p.add_argument_group(f"{cfg_cls.__name__} (also settable in --config FILE.toml)")
    comments = _field_comments(cfg_cls)
    for name, f, t in _iter_fields(cfg_cls):
        default = (
            f.default
            if f.default is not dataclasses.MISSING
            else (f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        )
        helptxt = (f.metadata.get("help", "") or comments.get(name, "")).replace("%", "%%")
        helptxt = (helptxt + f" (default {default!r})").strip()
        if get_origin(t) is Literal:
            helptxt += f"; one of {', '.join(map(str, get_args(t)))}"
        g.add_argument(_flag(name), dest="cfg__" + name, default=None, metavar="V", help=helptxt)


def config_from_mapping(cfg_cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    """Build a config dataclass from a (possibly nested) mapping; unknown keys are errors."""
    hints = typing.get_type_hints(cfg_cls)
    names = {f.name for f in dataclasses.fields(cfg_cls)}
    unknown = set(data) - names
    if unknown:
        raise ConfigError(f"{prefix}{sorted(unknown)[0]}: unknown key (valid: {', '.join(sorted(names))})")
    kw: dict[str, Any] = {}
    for f in dataclasses.fields(cfg_cls):
        if f.name not in data:
            continue
        t = hints[f.name]
        if _is_config_class(t):
            if not isinstance(data[f.name], dict):
                raise ConfigError(f"{prefix}{f.name}: expected a table")
            kw[f.name] = config_from_mapping(t, data[f.name], prefix + f.name + ".")
        else:
            kw[f.name] = _parse_value(t, data[f.name], prefix + f.name)
    cfg = cfg_cls(**kw)
    check = getattr(cfg, "validate", None)
    if callable(check):
        check()
    return cfg


def config_from_args(cfg_cls: type, a: argparse.Namespace) -> Any:
    data: dict[str, Any] = {}
    if getattr(a, "config", None):
        path = Path(a.config)
        if not path.is_file():
            raise ConfigError(f"--config: file {str(path)!r} not found")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"--config {path}: not valid TOML: {exc}") from None
    for name, _f, _t in _iter_fields(cfg_cls):
        v = getattr(a, "cfg__" + name, None)
        if v is None:
            continue
        # place a flattened name back into the nested mapping
        node, cls, rest = data, cfg_cls, name
        while True:
            hints = typing.get_type_hints(cls)
            sub = next(
                (
                    g.name
                    for g in dataclasses.fields(cls)
                    if _is_config_class(hints[g.name]) and rest.startswith(g.name + "_")
                ),
                None,
            )
            if sub is None:
                node[rest] = v
                break
            node = node.setdefault(sub, {})
            cls, rest = hints[sub], rest[len(sub) + 1 :]
    return config_from_mapping(cfg_cls, data)


def _jsonable(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {k: _jsonable(v) for k, v in dataclasses.asdict(x).items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    return x if isinstance(x, (int, float, str, bool, type(None))) else repr(x)


NodeFactory = Callable[[Any, RuntimeConfig, argparse.Namespace], Node]
"""How a service builds its node: ``make_node(cfg, rt, args)`` with the service config (None
without a config class), the runtime config and the parsed flags (for the service's
``extra_args``). Each ``services/<name>/__main__.py`` says which of them its node takes."""


def service_main(
    make_node: NodeFactory,
    cfg_cls: type | None,
    argv: list[str] | None = None,
    *,
    name: str,
    description: str = "",
    extra_args: Callable[[argparse.ArgumentParser], None] | None = None,
    runtime_overrides: Callable[[argparse.Namespace], dict[str, Any]] | None = None,
) -> int:
    """Parse flags, build config and node (``make_node``), run until SIGINT/SIGTERM. Returns the exit code.

    ``name`` is the service's name (``python -m services.<name>``, the log prefix).
    """
    p = argparse.ArgumentParser(
        prog=f"python -m services.{name}", description=description, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    if cfg_cls is not None:
        p.add_argument("--config", default="", metavar="FILE.toml", help="service config file (flags override it)")
        add_config_args(p, cfg_cls)
    if extra_args:
        extra_args(p)
    add_runtime_args(p)
    a = p.parse_args(argv)
    setup_logging(name, a.log_level)
    log = logging.getLogger(name)
    try:
        cfg = config_from_args(cfg_cls, a) if cfg_cls is not None else None
        rt = runtime_from_args(a, **(runtime_overrides(a) if runtime_overrides else {}))
    except (ConfigError, RuntimeConfigError, ValueError) as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    log.info("config: %s", json.dumps(_jsonable(cfg)))
    log.info("runtime: %s", json.dumps(_jsonable(rt)))
    try:
        node = make_node(cfg, rt, a)
    except (ConfigError, ValueError, OSError) as exc:
        log.error("cannot start: %s", exc)
        return 2

    def _stop(signum: int, frame: FrameType | None) -> None:
        log.info("signal %d: stopping", signum)
        node.request_stop()

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    try:
        code = node.run()
    except KeyboardInterrupt:
        code = 0
    _exit_if_program(code)
    return code


def _exit_if_program(code: int) -> None:
    """As a program (python -m services.X), leave without interpreter teardown.

    Native libraries' threads (TBB, OpenMP, Zenoh's runtime) can abort a process at
    teardown ("terminate called without an active exception") after all work is done and
    written; the node has closed its session and files by now, so skip the teardown.
    """
    import os

    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if spec is not None and spec.name.startswith("services."):
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
