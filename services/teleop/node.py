"""Teleop node: the human's command u^H on teleop/command at 50 Hz.

Operators: ``joystick`` (Linux joystick API, DualShock 4 mapping), ``keyboard`` (the
terminal), ``sim`` (the scenario's simulated operator: the Boltzmann model of eq. (4) with
the scenario's theta, beta and seed, or the human-like operator of core/human.py when the
scenario says ``model = "human"``, seeing the true pose from sim/truth), or a scripted
driver by name (``human``, ``straight``, ``car_like``, ``adversarial``, ``none``).
"""

from __future__ import annotations

import math
import os
import select
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, BinaryIO, Literal

import numpy as np

from services.runtime import Node, RuntimeConfig
from shared_msgs import Header, TeleopCommand, topics

from .core import (
    Driver,
    HudState,
    JoystickMapping,
    JoystickState,
    KeyboardState,
    TeleopError,
    hud_line,
    joystick_command,
    js_event,
    make_driver,
    mapping_from_dict,
)

__all__ = ["TeleopConfig", "TeleopNode", "TeleopError", "check_joystick", "load_joystick_map"]


@dataclass
class TeleopConfig:
    operator: Literal[
        "sim", "joystick", "keyboard", "boltzmann", "human", "straight", "car_like", "adversarial", "none"
    ] = "sim"
    scenario: str = ""  # scenario file: goal, obstacles and the simulated operator's parameters
    rate_hz: float = 50.0
    decision_period_s: float = 0.1  # a simulated operator decides every T_s of the paper's model [s]
    device: str = "/dev/input/js0"  # joystick device (any Linux joystick, /dev/input/jsN)
    joystick_map: str = ""  # TOML file of the joystick's axes and buttons (default: the DualShock 4's)
    hud: Literal["auto", "on", "off"] = "auto"  # the one-line HUD on the terminal (auto: when one is on stdin)
    v_max: float = 0.4  # [m/s] the planner's box
    omega_max: float = 0.8  # [rad/s]
    truth_max_age_ms: float = 200.0  # a simulated operator lets go when it cannot see the robot
    end_at_goal: bool = True  # a simulated operator ends the trial (mission/stop) once at the goal
    goal_hold_s: float = 1.0  # ... after the robot stayed within the goal tolerance this long [s]

    def validate(self) -> None:
        """Raise :class:`TeleopError` naming the first bad value."""
        for key in ("rate_hz", "decision_period_s"):
            if not getattr(self, key) > 0:
                raise TeleopError(f"{key}: must be positive, got {getattr(self, key)!r}")
        if self.hud not in ("auto", "on", "off"):
            raise TeleopError(f"hud: {self.hud!r} is not one of auto, on, off")
        if self.operator not in ("joystick", "keyboard") and not self.scenario:
            raise TeleopError(
                f"operator: {self.operator!r} needs --scenario (goal and obstacles); "
                "joystick and keyboard run without one"
            )


class TeleopNode(Node):
    SERVICE = "teleop"

    def __init__(self, cfg: TeleopConfig, rt: RuntimeConfig):
        cfg.validate()
        super().__init__(rt, name="teleop", rate_hz=cfg.rate_hz)
        self.cfg = cfg
        self.out = self.publisher(topics.TELEOP_COMMAND)
        self.stop_pub = self.publisher(topics.MISSION_STOP)
        self.goal_tolerance = 0.25
        self._at_goal_since_ns: int | None = None
        self._stop_sent = False
        self.truth = self.latest(topics.SIM_TRUTH, max_age_ms=cfg.truth_max_age_ms, pull=True, at_my_rate=True)
        self.goal_in = self.latest(topics.MISSION_GOAL)
        self.plan_status = self.latest(topics.PLANNER_STATUS)
        self.plan_cmd = self.latest(topics.CMD_VEL)
        self.hud_state = HudState()
        self._hud_tty: Any = None
        self._device_lost = False
        self._kb_raw = threading.Event()  # the terminal is in cbreak mode: keys typed from now on count
        self.time_limit_s = 0.0
        self.driver: Driver | None = None
        self.goal: tuple[float, float, float] | None = None
        self.obstacles = np.zeros((0, 3))
        self._cmd = (0.0, 0.0, False, False)
        self._next_decision_ns = 0
        self.device = (
            cfg.operator
            if cfg.operator in ("joystick", "keyboard")
            else ("sim" if cfg.operator in ("sim", "boltzmann") else f"scripted:{cfg.operator}")
        )
        if cfg.scenario:
            from services.common.scenario import load_scenario

            sc = load_scenario(cfg.scenario)
            self.goal = sc.goal.pose
            self.goal_tolerance = sc.goal.tolerance
            self.obstacles = sc.obstacles_array()
            self.time_limit_s = float(sc.run.time_limit)
            model = sc.operator.model if cfg.operator == "sim" else cfg.operator
            if model not in ("joystick", "keyboard"):
                self.driver = make_driver(
                    model,
                    sc.operator.theta,
                    sc.operator.beta,
                    sc.operator.seed,
                    cfg.v_max,
                    cfg.omega_max,
                    human=sc.operator,
                    dt=cfg.decision_period_s,
                    room=sc.world.size if sc.world.walls else None,
                    goal_tolerance=sc.goal.tolerance,
                )
        self._js: BinaryIO | None = None
        self._kb: KeyboardState | None = None
        if cfg.operator == "joystick":
            self._js_map = load_joystick_map(cfg.joystick_map)
            check_joystick(cfg.device)
            self._js_state = JoystickState()
            self._js = open(cfg.device, "rb", buffering=0)
        if cfg.operator == "keyboard":
            if not sys.stdin.isatty():
                raise TeleopError("--operator keyboard needs a terminal on stdin")
            self._kb = KeyboardState(cfg.v_max, cfg.omega_max)
        if cfg.hud == "on" or (cfg.hud == "auto" and cfg.operator in ("keyboard", "joystick")):
            self._hud_tty = _open_tty()

    def on_start(self) -> None:
        if self._js is not None:
            threading.Thread(target=self._read_joystick, daemon=True).start()
        if self._kb is not None:
            threading.Thread(target=self._read_keyboard, daemon=True).start()
            print("keyboard teleop: w/s speed, a/d yaw, x zero, space e-stop, r reset", file=sys.stderr)
        if self._hud_tty is not None:
            threading.Thread(target=self._run_hud, daemon=True).start()

    def _run_hud(self) -> None:
        """The HUD line at 10 Hz (wall clock: a person reads it) on the terminal of stdin."""
        tty = self._hud_tty
        if self._kb is not None:
            self._kb_raw.wait(timeout=5.0)  # keys typed before (tty.setcbreak flushes them) would be lost
            tty.write("keys: w/s speed, a/d yaw, x zero, space e-stop, r reset\r\n")
        while not self.stopping:
            try:
                width = os.get_terminal_size(tty.fileno()).columns
            except OSError:
                width = 0
            try:
                tty.write("\r" + hud_line(self.hud_state, width) + "\x1b[K")
                tty.flush()
            except OSError:
                return
            time.sleep(0.1)
        try:
            tty.write("\r\n")
            tty.flush()
        except OSError:
            pass

    def _read_joystick(self) -> None:
        js = self._js
        assert js is not None
        while not self.stopping:
            r, _, _ = select.select([js], [], [], 0.2)
            if not r:
                continue
            raw = js.read(8)
            if not raw or len(raw) != 8:
                self.log.error("joystick %s disconnected", self.cfg.device)
                self._device_lost = True
                self._cmd = (0.0, 0.0, False, True)
                return
            _, value, typ, num = js_event(raw)
            self._js_state.apply(value, typ, num, self._js_map)
            self._cmd = joystick_command(self._js_state, self._js_map, self.cfg.v_max, self.cfg.omega_max)

    def _read_keyboard(self) -> None:
        import termios
        import tty

        kb = self._kb
        assert kb is not None
        fd = sys.stdin.fileno()
        old = termios.tcgetattr(fd)
        try:
            tty.setcbreak(fd)
            self._kb_raw.set()
            while not self.stopping:
                r, _, _ = select.select([fd], [], [], 0.1)
                if r:  # every key typed (os.read: a buffered sys.stdin.read(1) would hold the rest back)
                    try:
                        data = os.read(fd, 64)
                    except OSError:  # EIO: the terminal hung up
                        data = b""
                    if not data:  # the terminal closed
                        self.log.error("keyboard: the terminal closed")
                        self._device_lost = True
                        kb.key(" ", time.monotonic())
                        self._cmd = kb.command(time.monotonic())
                        return
                    now = time.monotonic()
                    for ch in data.decode(errors="replace"):
                        kb.key(ch, now)
                self._cmd = kb.command(time.monotonic())
        finally:
            try:
                termios.tcsetattr(fd, termios.TCSADRAIN, old)
            except termios.error:  # the terminal is gone
                pass

    def step(self, t_ns: int) -> None:
        g = self.goal_in.get()
        if g is not None:
            self.goal = (g.x, g.y, g.yaw)
        if self.driver is not None:
            if t_ns >= self._next_decision_ns:
                self._next_decision_ns = t_ns + int(round(self.cfg.decision_period_s * 1e9))
                tr = self.truth.get()
                if tr is None or not self.truth.fresh() or self.goal is None:
                    self._cmd = (0.0, 0.0, False, False)
                else:
                    x = (float(tr.position[0]), float(tr.position[1]), float(tr.yaw))
                    c = self.driver.act(x, self.goal, self.obstacles)
                    self._cmd = (c.v, c.omega, c.deadman, False)
                    self._check_goal(x, t_ns)
        v, w, deadman, estop = self._cmd
        if self._hud_tty is not None:
            self.hud_state = self._hud_snapshot(t_ns)
        self.out.put(
            TeleopCommand(
                header=Header(),
                v=float(v),
                omega=float(w),
                deadman=bool(deadman),
                estop=bool(estop),
                device=self.device,
            )
        )

    def _hud_snapshot(self, t_ns: int) -> HudState:
        v, w, deadman, estop = self._cmd
        st, cmd, tr = self.plan_status.get(), self.plan_cmd.get(), self.truth.get()
        kw: dict[str, Any] = {}
        if st is not None:
            kw.update(
                status_age_s=self.plan_status.age_ms() / 1e3,
                mode=st.mode,
                lam=float(st.lam),
                u=(float(st.u[0]), float(st.u[1])),
                min_barrier_m=float(st.min_barrier),
                idle=bool(st.idle),
                guarded=bool(st.guarded),
                takeover=bool(st.takeover),
                reason=st.reason,
                max_slack=float(st.max_slack),
            )
        if cmd is not None:
            kw.update(
                cmd_age_s=self.plan_cmd.age_ms() / 1e3,
                cmd_stop=bool(cmd.stop),
                cmd_mode=cmd.mode,
                cmd_reason=cmd.reason,
            )
        if tr is not None and self.truth.fresh():
            kw["clearance_m"] = float(tr.footprint_clearance)
        return HudState(
            stick_v=float(v),
            stick_omega=float(w),
            deadman=bool(deadman),
            estop=bool(estop),
            device=self.device,
            device_lost=self._device_lost,
            stack_time_s=t_ns / 1e9 if self.rt.clock != "wall" else None,  # the wall clock's is the epoch
            time_limit_s=self.time_limit_s,
            **kw,
        )

    def _check_goal(self, x: tuple[float, float, float], t_ns: int) -> None:
        goal = self.goal
        if not self.cfg.end_at_goal or self._stop_sent or goal is None:
            return
        if math.hypot(x[0] - goal[0], x[1] - goal[1]) > self.goal_tolerance:
            self._at_goal_since_ns = None
            return
        if self._at_goal_since_ns is None:
            self._at_goal_since_ns = t_ns
        if t_ns - self._at_goal_since_ns >= self.cfg.goal_hold_s * 1e9:
            from shared_msgs import MissionStop

            self.stop_pub.put(MissionStop(header=Header(), reason="goal reached"))
            self._stop_sent = True
            self.log.info("goal reached: ending the trial")

    def health_detail(self) -> dict[str, Any]:
        v, w, deadman, estop = self._cmd
        return {"operator": self.cfg.operator, "v": v, "omega": w, "deadman": deadman, "estop": estop}


def load_joystick_map(path: str) -> JoystickMapping:
    """The mapping in a TOML file (services/teleop/joysticks/*.toml), or the DualShock 4's for ""."""
    if not path:
        return JoystickMapping()
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    try:
        with open(path, "rb") as f:
            d = tomllib.load(f)
    except FileNotFoundError:
        raise TeleopError(f"joystick map {path}: no such file (see services/teleop/joysticks/ for examples)") from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise TeleopError(f"joystick map {path}: cannot read it: {exc}") from None
    return mapping_from_dict(d, f"joystick map {path}")


JOYSTICK_MAJOR = 13  # Linux input devices (joydev's /dev/input/jsN)


def list_joysticks() -> list[str]:
    """The Linux joystick devices present (/dev/input/jsN)."""
    try:
        return sorted("/dev/input/" + p for p in os.listdir("/dev/input") if p.startswith("js"))
    except OSError:
        return []


def check_joystick(device: str) -> None:
    """Raise :class:`TeleopError` at once when ``device`` is not a readable joystick."""
    if not os.path.exists(device):
        present = list_joysticks()
        found = f"joysticks present: {', '.join(present)}" if present else "no joystick present"
        raise TeleopError(
            f"no joystick at {device} ({found}): plug one in (a DualShock 4 by default; --joystick-map for "
            f"another), choose it with --device, or use --operator keyboard / sim"
        )
    import stat

    st = os.stat(device)
    # a FIFO carrying the js protocol (a joystick relayed from another machine, or a test's) is
    # accepted as well: the reader checks every 8-byte event all the same
    is_js = stat.S_ISCHR(st.st_mode) and os.major(st.st_rdev) == JOYSTICK_MAJOR
    if not (is_js or stat.S_ISFIFO(st.st_mode)):
        raise TeleopError(
            f"{device} is not a joystick (the Linux joystick API's devices are /dev/input/jsN, character major "
            f"{JOYSTICK_MAJOR}, or a FIFO speaking its protocol; present: {', '.join(list_joysticks()) or 'none'})"
        )
    if not os.access(device, os.R_OK):
        raise TeleopError(
            f"joystick {device} is not readable by this user: add yourself to its group "
            f"(ls -l {device}, usually 'input') and log in again"
        )


def _open_tty() -> Any:
    """The terminal on stdin, opened for writing (the HUD goes where the keys come from), or None."""
    try:
        if not sys.stdin.isatty():
            return None
        return open(os.ttyname(sys.stdin.fileno()), "w", buffering=1)
    except (OSError, ValueError, AttributeError):
        return None
