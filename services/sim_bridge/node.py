"""The sim bridge on the runtime: clock master, 500 Hz, physics in ``advance``.

Per tick k (lockstep: after every service due at k has delivered):
  step(k)    read ``go2/low_cmd`` (and ``safety/cmd_vel`` in kinematic mode) as visible at k,
             if fresh (received within the watchdog, on the bridge's own clock);
             publish the state at k: ``go2/low_state``, ``go2/base_state``, ``sim/truth``,
             and ``go2/lidar`` at frame ends; the runtime then publishes ``clock`` k;
  advance(k) physics from k to k+1 under the command visible at k (the WBC's command from
             release k-1: one tick of transport latency, as on the robot).
Every output is stamped by the runtime with its visibility time; for ``go2/lidar`` that is
the frame end, so the frame starts at ``stamp_ns - frame_period`` and point i was measured
at ``stamp_ns - frame_period + time_offsets[i]``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from services.common.outcome import RunOutcome
from services.common.scenario import load_scenario
from services.runtime import Node, RuntimeConfig
from shared_msgs import SimTruth, topics

from .core import SimCfg, SimCore
from .hop import HopMeter

__all__ = ["SimBridgeCfg", "SimBridgeNode"]

log = logging.getLogger("sim_bridge")


@dataclass(frozen=True)
class SimBridgeCfg(SimCfg):
    """SimCfg plus the scenario and the node's own options."""

    scenario: str = "lab_gA"  # scenario file or shipped name (services/common/scenarios)
    viewer_every_ticks: int = 8  # --viewer: sync the passive viewer every this many ticks
    summary: str = ""  # write a JSON summary (digest, counters, final truth) here at stop
    # kinematic mode: the command the base follows: the safety stage's output (default), or the
    # planner's directly (the paper's path, no robot-side filter)
    cmd_vel_topic: Literal["safety/cmd_vel", "planner/cmd_vel"] = "safety/cmd_vel"
    outcome: str = ""  # write the outcome from the truth (services.common.outcome) here, every second and at stop


class SimBridgeNode(Node):
    SERVICE = "sim_bridge"

    def __init__(self, cfg: SimBridgeCfg, rt: RuntimeConfig, args=None):
        kin = bool(getattr(args, "kinematic", False))
        if kin and not cfg.kinematic.enabled:
            cfg = dataclasses.replace(cfg, kinematic=dataclasses.replace(cfg.kinematic, enabled=True))
        rt.clock_master = True
        rt.tick_ns = cfg.tick_ns
        super().__init__(rt, name="sim_bridge", rate_hz=1e9 / cfg.tick_ns, clock_master=True)
        self.cfg = cfg
        self.core = SimCore(load_scenario(cfg.scenario), cfg)
        self.low_cmd = self.latest(topics.LOW_CMD, max_age_ms=cfg.lowlevel.watchdog_ms)
        cmd_topic = topics.SAFE_CMD_VEL if cfg.cmd_vel_topic == topics.SAFE_CMD_VEL.name else topics.CMD_VEL
        self.cmd_vel = self.latest(cmd_topic, max_age_ms=cfg.kinematic.cmd_timeout_s * 1e3)
        # the 500 Hz streams also at each follower rate's release ticks, for the slower readers
        self.pub_low = self.publisher(topics.LOW_STATE, rate_copies=True)
        self.pub_base = self.publisher(topics.BASE_STATE, rate_copies=True)
        # the 10 Hz truth copy also for tandem up's progress line, outside the lockstep
        self.pub_truth = self.publisher(topics.SIM_TRUTH, rate_copies=True, copy_always_hz=(10.0,))
        self.pub_lidar = self.publisher(topics.LIDAR)
        self._cmd = None
        self._vel = None
        self.physics_ms = 0.0
        self.lidar_ms = 0.0  # casting time of the last complete frame [ms]
        self._lidar_acc = 0.0
        self.viewer = None
        self._want_viewer = bool(getattr(args, "viewer", False))
        self._truth_hash = hashlib.sha256()
        self._last_truth: SimTruth | None = None
        goal = self.core.scenario.goal
        self.outcome = RunOutcome(goal=tuple(goal.pose), tolerance=goal.tolerance)
        self._outcome_written = 0.0  # time.monotonic() of the last periodic write
        # real time: the 500 Hz hop, go2/low_state of tick k out -> go2/low_cmd stamped k in [ms]
        self.hop = HopMeter()
        self.low_cmd.on_arrival = self.hop.on_command

    def on_start(self) -> None:
        if (
            self._want_viewer
            and sys.platform.startswith("linux")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
        ):
            self.log.error("--viewer: no display (DISPLAY / WAYLAND_DISPLAY unset); running headless")
        elif self._want_viewer:
            try:
                import mujoco.viewer

                self.viewer = mujoco.viewer.launch_passive(self.core.m, self.core.d)
            except Exception as exc:  # no display: keep running headless
                self.log.error("--viewer: cannot open the MuJoCo viewer (%s); running headless", exc)
        self.log.info(
            "scenario %s, %s mode, physics dt %g s, %d substeps per tick",
            self.core.scenario.name,
            "kinematic" if self.core.kinematic else "dynamic",
            self.cfg.physics_dt,
            self.cfg.substeps,
        )

    def step(self, t_ns: int) -> None:
        # only a command received within its deadline reaches the core: a stale one (old stamp, or
        # not received for longer than the watchdog) leaves the core's watchdog running, whatever
        # its header says (the runtime measures age from the earlier of stamp and arrival)
        self._cmd = self.low_cmd.get() if self.low_cmd.fresh() else None
        self._vel = self.cmd_vel.get() if self.cmd_vel.fresh() else None
        out = self.core.outputs()  # at tick 0 the initial state, then what advance() stepped to
        self.hop.on_state(t_ns)
        self.pub_low.put(out.low_state)
        self.pub_base.put(out.base_state)
        self.pub_truth.put(out.truth)
        if out.lidar is not None:
            self.pub_lidar.put(out.lidar)
        tr = out.truth
        self._truth_hash.update(
            np.asarray(tr.position).tobytes() + np.asarray(tr.quat).tobytes() + tr.tick.to_bytes(8, "little")
        )
        self._last_truth = tr
        pos: Any = tr.position  # (3,) [m]
        self.outcome.add(
            tr.header.stamp_ns / 1e9,
            float(pos[0]),
            float(pos[1]),
            tr.min_obstacle_distance,
            tr.obstacle_contacts,
            tr.wall_contacts,
            tr.fell,
            tr.footprint_clearance,
            tr.footprint_wall_clearance,
        )
        if self.cfg.outcome and time.monotonic() - self._outcome_written >= 1.0:
            self._write_outcome(complete=False)

    def _write_outcome(self, complete: bool) -> None:
        """The outcome so far into ``cfg.outcome`` (replaced atomically: a reader never sees half a file)."""
        self._outcome_written = time.monotonic()
        doc: dict[str, Any] = {
            "complete": complete,
            "scenario": self.core.scenario.name,
            "outcome": self.outcome.as_dict(),
        }
        if self.stop_reason:  # the mission stop that really ended the run (the recording holds every one sent)
            doc["ended_by"] = {"reason": self.stop_reason, "by": self.stop_by, "t_s": self.stop_t_s}
        tmp = self.cfg.outcome + ".tmp"
        try:
            with open(tmp, "w") as f:
                json.dump(doc, f, indent=1)
            os.replace(tmp, self.cfg.outcome)
        except OSError as exc:  # a full disk must not stop the physics: said, counted, the run goes on
            self.counters.count_error(f"cannot write the outcome to {self.cfg.outcome}", exc)

    def advance(self, t_ns: int) -> None:
        t0 = time.perf_counter()
        out = self.core.step(self._cmd, self._vel)
        self.physics_ms = (time.perf_counter() - t0) * 1e3 - out.lidar_ms
        self._lidar_acc += out.lidar_ms
        if out.lidar is not None:
            self.lidar_ms, self._lidar_acc = self._lidar_acc, 0.0
        if self.viewer is not None and self.core.tick % self.cfg.viewer_every_ticks == 0:
            if self.viewer.is_running():
                self.viewer.sync()
            else:
                self.request_stop()

    def health_state(self) -> str:
        mode = self.core.ll.mode
        return "fallback" if mode in ("watchdog", "damping", "startup_damping") and not self.core.kinematic else "ok"

    def health_detail(self) -> dict:
        d = self.core.counters()
        d.update(
            {
                "physics_ms": round(self.physics_ms, 4),
                "lidar_frame_ms": round(self.lidar_ms, 3),
                "scenario": self.core.scenario.name,
                "hop_ms": self.hop.summary(),
            }
        )
        return d

    def on_stop(self) -> None:
        if self.cfg.outcome:
            self._write_outcome(complete=True)
        if self.viewer is not None:
            try:
                self.viewer.close()
            except Exception:
                pass
        if self.cfg.summary:
            tr = self._last_truth
            summary = {
                "truth_digest": self._truth_hash.hexdigest(),
                "core_digest": self.core.truth_digest(),
                "counters": self.core.counters(),
                "bad_messages": self.bad_messages,
                "final_truth": None
                if tr is None
                else {
                    "tick": tr.tick,
                    "position": np.asarray(tr.position).tolist(),
                    "quat": np.asarray(tr.quat).tolist(),
                    "fell": tr.fell,
                    "fell_latched": tr.fell_latched,
                    "obstacle_contacts_total": tr.obstacle_contacts_total,
                },
            }
            with open(self.cfg.summary, "w") as f:
                json.dump(summary, f, indent=1)
