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
    JoystickMapping,
    JoystickState,
    KeyboardState,
    TeleopError,
    joystick_command,
    js_event,
    make_driver,
)

__all__ = ["TeleopConfig", "TeleopNode", "TeleopError"]


@dataclass
class TeleopConfig:
    operator: Literal[
        "sim", "joystick", "keyboard", "boltzmann", "human", "straight", "car_like", "adversarial", "none"
    ] = "sim"
    scenario: str = ""  # scenario file: goal, obstacles and the simulated operator's parameters
    rate_hz: float = 50.0
    decision_period_s: float = 0.1  # a simulated operator decides every T_s of the paper's model [s]
    device: str = "/dev/input/js0"  # joystick device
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
        self.truth = self.latest(topics.SIM_TRUTH, max_age_ms=cfg.truth_max_age_ms)
        self.goal_in = self.latest(topics.MISSION_GOAL)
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
            if not os.path.exists(cfg.device):
                raise TeleopError(
                    f"no joystick at {cfg.device}: plug in a DualShock 4 (or any joystick) or use "
                    f"--operator keyboard / sim"
                )
            self._js_state, self._js_map = JoystickState(), JoystickMapping()
            self._js = open(cfg.device, "rb", buffering=0)
        if cfg.operator == "keyboard":
            if not sys.stdin.isatty():
                raise TeleopError("--operator keyboard needs a terminal on stdin")
            self._kb = KeyboardState(cfg.v_max, cfg.omega_max)

    def on_start(self) -> None:
        if self._js is not None:
            threading.Thread(target=self._read_joystick, daemon=True).start()
        if self._kb is not None:
            threading.Thread(target=self._read_keyboard, daemon=True).start()
            print("keyboard teleop: w/s speed, a/d yaw, x zero, space e-stop, r reset", file=sys.stderr)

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
            while not self.stopping:
                r, _, _ = select.select([sys.stdin], [], [], 0.1)
                if r:
                    kb.key(sys.stdin.read(1), time.monotonic())
                self._cmd = kb.command(time.monotonic())
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, old)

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
