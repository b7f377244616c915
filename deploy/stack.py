"""Stack files (``deploy/stacks/*.toml``): which services run, with which arguments, where.

```toml
name = "sim"
router = { listen = ["tcp/127.0.0.1:7447"] }

[[service]]
name = "sim_bridge"                 # service name (its health/liveliness name)
module = "services.sim_bridge"      # run as python -m <module>
args = ["--scenario", "{scenario}"] # placeholders: {scenario} {mode} {planner_profile} {operator} {run_dir} {robot}
                                    # {device} {joystick_map} (teleop's joystick)
host = "robot"                      # robot | workstation: which side of a LAN split runs it
clock_master = true                 # the lockstep clock master (exactly one per sim stack)
lockstep = true                     # takes part in the lockstep barrier (default true)
restart = "never"                   # never | on-failure (planner, recorder, viewer only)
restart_backoff_s = 1.0             # on-failure: wait this long before a restart, doubled each time [s]
restart_max = 3                     # on-failure: at most this many restarts, then the death is a failure
when = ""                           # "" | "kinematic" | "legged": run only in that base mode
only_with = ""                      # "" | an option of tandem up (e.g. "ros2", "foxglove"): run only when it is on
not_with = ""                       # "" | an option of tandem up (e.g. "ros2_operator"): not run when it is on
priority = 70                       # real-time runs: SCHED_FIFO priority 1-99 (0: normal scheduling)
cores_needed = 0.8                  # real-time runs: its CPU need [cores], measured (tandem bench stack);
                                    # FIFO only while the needs fit the kernel's RT bandwidth (deploy/rt_budget.py)
cores_needed_kinematic = 0.5        # the same with --kinematic (default: cores_needed)
nice = 0                            # real-time runs: nice value -20..19 for normal-scheduled services
cpu = 1                             # real-time runs: pin to this core when there are enough (deploy/pinning.py)
# publishes = ["toy/a"]             # keys it publishes, for the router's ACL (default: read from its code)
```

``router = { listen = [...], priority = 75, cores_needed = 0.2 }`` sets the router's the same way.
Priorities apply only when the stack is paced by the wall clock (``tandem up --realtime``, the
robot): in lockstep nothing depends on who runs first.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from shared_msgs.errors import TandemError

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]

__all__ = [
    "ServiceSpec",
    "Stack",
    "StackError",
    "load_stack",
    "STACK_DIR",
    "PROFILES",
    "RESTARTABLE_MODULES",
    "OPTIONS",
]

STACK_DIR = Path(__file__).resolve().parent / "stacks"
PROFILES = ("sim", "robot", "workstation")


class StackError(TandemError, ValueError):
    """A malformed stack file; the message names the key."""


@dataclass(frozen=True)
class ServiceSpec:
    name: str
    module: str
    args: tuple[str, ...] = ()
    host: str = "robot"
    clock_master: bool = False
    lockstep: bool = True
    restart: str = "never"
    when: str = ""
    priority: int = 0  # SCHED_FIFO priority in wall-clock runs (0: normal scheduling)
    nice: int = 0  # nice value in wall-clock runs (normal scheduling only)
    publishes: tuple[str, ...] | None = None  # keys it publishes (ACL); None: derived from its code
    restart_backoff_s: float = 1.0  # on-failure: first wait before a restart, doubled each time [s]
    restart_max: int = 3  # on-failure: restarts allowed before a death is a failure
    only_with: str = ""  # run only when ``tandem up`` turns this option on (e.g. "ros2": --ros2)
    not_with: str = ""  # not run when this option is on (e.g. teleop under "ros2_operator": --operator ros2)
    cpu: int = -1  # real-time runs: the core to pin it to when there are enough (-1: not pinned)
    cores_needed: float = 0.0  # real-time runs: its measured CPU need [cores], for the FIFO budget
    cores_needed_kinematic: float | None = None  # the same in the kinematic base mode (None: cores_needed)

    def need(self, kinematic: bool) -> float:
        """Its CPU need in real time in this base mode [cores]."""
        if kinematic and self.cores_needed_kinematic is not None:
            return self.cores_needed_kinematic
        return self.cores_needed


@dataclass(frozen=True)
class Stack:
    name: str
    services: tuple[ServiceSpec, ...]
    router_listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    source: str = ""
    router_priority: int = 0
    router_cores_needed: float = 0.0

    def realtime_needs(self, specs: list[ServiceSpec], kinematic: bool) -> list[tuple[str, int, float]]:
        """(name, FIFO priority, measured CPU need [cores]) of the router and of ``specs``, in this base mode."""
        return [("router", self.router_priority, self.router_cores_needed)] + [
            (s.name, s.priority, s.need(kinematic)) for s in specs
        ]

    def for_profile(
        self, profile: str, kinematic: bool = False, options: frozenset[str] = frozenset()
    ) -> list[ServiceSpec]:
        """The services of a run: its profile, its base mode and the options ``tandem up`` turned on."""
        if profile not in PROFILES:
            raise StackError(f"profile {profile!r} is not one of {', '.join(PROFILES)}")
        out = []
        for s in self.services:
            if s.when == "kinematic" and not kinematic:
                continue
            if s.when == "legged" and kinematic:
                continue
            if (s.only_with and s.only_with not in options) or (s.not_with and s.not_with in options):
                continue
            if profile == "sim" or s.host == profile:
                out.append(s)
        return out


_SERVICE_KEYS = {
    "name",
    "module",
    "args",
    "host",
    "clock_master",
    "lockstep",
    "restart",
    "restart_backoff_s",
    "restart_max",
    "when",
    "priority",
    "nice",
    "publishes",  # for the router's access-control list (deploy/acl.py)
    "only_with",
    "not_with",
    "cpu",  # real-time runs: pin to this core (deploy/pinning.py)
    "cores_needed",  # real-time runs: the CPU it needs, for the FIFO budget (deploy/rt_budget.py)
    "cores_needed_kinematic",
}
# the options of tandem up a service may depend on (only_with / not_with)
OPTIONS = ("ros2", "ros2_operator", "foxglove")
# the services that may be restarted on failure; never the 500 Hz loops (the bridges, wbc,
# srb_mpc): they must not come back mid-motion, the robot damps instead
RESTARTABLE_MODULES = ("services.planner", "services.recorder", "services.viewer")
# and why not the others that one might expect
NOT_RESTARTABLE = {
    "services.perception": (
        "a restarted perception starts its odometry again at the scenario's start pose, wherever the "
        "robot is: the planner would then drive by a wrong pose (measured: a wall contact of 3.5 s after "
        "a restart in --realtime --kinematic); it needs to start from the robot's current pose first"
    ),
}


def _restart_policy(s: dict, where: str) -> tuple[str, float, int]:
    """(restart, restart_backoff_s, restart_max) of one service entry, checked."""
    restart = s.get("restart", "never")
    if restart not in ("never", "on-failure"):
        raise StackError(f"{where}.restart: {restart!r} is not never or on-failure")
    if restart == "on-failure" and s["module"] in NOT_RESTARTABLE:
        raise StackError(
            f'{where}.restart: "on-failure" is not allowed for {s["name"]} ({s["module"]}): '
            f"{NOT_RESTARTABLE[s['module']]}"
        )
    if restart == "on-failure" and s["module"] not in RESTARTABLE_MODULES:
        raise StackError(
            f'{where}.restart: "on-failure" is not allowed for {s["name"]} ({s["module"]}): only '
            f"{', '.join(m.split('.')[-1] for m in RESTARTABLE_MODULES)} may be restarted; the 500 Hz "
            f"loops (sim/go2 bridge, wbc, srb_mpc) must not come back mid-motion, the robot damps instead"
        )
    backoff = s.get("restart_backoff_s", 1.0)
    if isinstance(backoff, bool) or not isinstance(backoff, (int, float)) or not 0.0 <= backoff <= 60.0:
        raise StackError(f"{where}.restart_backoff_s: expected a number of seconds in [0, 60], got {backoff!r}")
    tries = _int_in(s.get("restart_max", 3), 1, 100, f"{where}.restart_max")
    if restart == "never" and ("restart_backoff_s" in s or "restart_max" in s):
        raise StackError(f'{where}: restart_backoff_s / restart_max need restart = "on-failure"')
    return restart, float(backoff), tries


def _int_in(v, lo: int, hi: int, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise StackError(f"{where}: expected an integer in [{lo}, {hi}], got {v!r}")
    return v


def _cores_in(v, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 256:
        raise StackError(f"{where}: expected a number of cores in [0, 256], got {v!r}")
    return float(v)


def load_stack(path: str | Path) -> Stack:
    p = Path(path)
    if not p.exists() and not p.suffix:
        p = STACK_DIR / f"{p.name}.toml"
    if not p.exists():
        shipped = ", ".join(sorted(q.stem for q in STACK_DIR.glob("*.toml")))
        raise StackError(f"stack file {str(path)!r} not found (shipped stacks: {shipped})")
    try:
        raw = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise StackError(f"{p}: not valid TOML: {exc}") from None
    unknown = set(raw) - {"name", "router", "service"}
    if unknown:
        raise StackError(f"{p}: {sorted(unknown)[0]}: unknown key (valid: name, router, service)")
    services = []
    names = set()
    for i, s in enumerate(raw.get("service", [])):
        where = f"{p.name}: service[{i}]"
        bad = set(s) - _SERVICE_KEYS
        if bad:
            raise StackError(f"{where}.{sorted(bad)[0]}: unknown key (valid: {', '.join(sorted(_SERVICE_KEYS))})")
        for k in ("name", "module"):
            if not isinstance(s.get(k), str) or not s[k]:
                raise StackError(f"{where}.{k}: required string")
        if s["name"] in names:
            raise StackError(f"{where}.name: {s['name']!r} appears twice")
        names.add(s["name"])
        host = s.get("host", "robot")
        if host not in ("robot", "workstation"):
            raise StackError(f"{where}.host: {host!r} is not robot or workstation")
        restart, backoff, tries = _restart_policy(s, where)
        when = s.get("when", "")
        if when not in ("", "kinematic", "legged"):
            raise StackError(f"{where}.when: {when!r} is not '', kinematic or legged")
        args = s.get("args", [])
        if not isinstance(args, list) or not all(isinstance(x, str) for x in args):
            raise StackError(f"{where}.args: expected a list of strings")
        gates = []
        for k in ("only_with", "not_with"):
            g = s.get(k, "")
            if g not in ("", *OPTIONS):
                raise StackError(f"{where}.{k}: {g!r} is not '' or one of {', '.join(OPTIONS)}")
            gates.append(g)
        prio = _int_in(s.get("priority", 0), 0, 99, f"{where}.priority")
        nice = _int_in(s.get("nice", 0), -20, 19, f"{where}.nice")
        publishes = s.get("publishes")
        if publishes is not None and (
            not isinstance(publishes, list)
            or not all(isinstance(x, str) and x and not x.startswith("/") for x in publishes)
        ):
            raise StackError(f"{where}.publishes: expected a list of keys relative to tandem/<robot>/")
        services.append(
            ServiceSpec(
                s["name"],
                s["module"],
                tuple(args),
                host,
                bool(s.get("clock_master", False)),
                bool(s.get("lockstep", True)),
                restart,
                when,
                prio,
                nice,
                None if publishes is None else tuple(publishes),
                backoff,
                tries,
                gates[0],
                gates[1],
                _int_in(s.get("cpu", -1), -1, 1023, f"{where}.cpu"),
                _cores_in(s.get("cores_needed", 0.0), f"{where}.cores_needed"),
                None
                if "cores_needed_kinematic" not in s
                else _cores_in(s["cores_needed_kinematic"], f"{where}.cores_needed_kinematic"),
            )
        )
    if sum(s.clock_master for s in services) > 1:
        raise StackError(f"{p.name}: more than one service has clock_master = true")
    router = raw.get("router", {})
    bad = set(router) - {"listen", "priority", "cores_needed"}
    if bad:
        raise StackError(f"{p.name}: router.{sorted(bad)[0]}: unknown key (valid: cores_needed, listen, priority)")
    listen = tuple(router.get("listen", ["tcp/127.0.0.1:7447"]))
    rprio = _int_in(router.get("priority", 0), 0, 99, f"{p.name}: router.priority")
    rneed = _cores_in(router.get("cores_needed", 0.0), f"{p.name}: router.cores_needed")
    return Stack(raw.get("name", p.stem), tuple(services), listen, str(p), rprio, rneed)
