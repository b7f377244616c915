"""The go2_bridge estimator on the locomotion stack's own closed-loop trot (bench/loco_loop.py).

``run_closed_loop_trot``: estimators observe the go2/low_state stream of the in-process loop
(SimCore + SRB NMPC + WBC) while the controllers use the sim's base_state: this measures the
estimator. ``run_estimator_in_the_loop``: the controllers run on the estimator's base_state
instead (what the robot does).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from bench.loco_loop import ClosedLoop, LoopConfig
from bench.scripted_sim import MotionCfg, ScriptedRun, estimator_input, metrics
from services.go2_bridge.core.estimator import EstimatorConfig, LinearKalmanEstimator
from services.go2_bridge.core.kinematics import LegKinematics
from services.sim_bridge.core import TickOutputs
from shared_msgs.errors import TandemError
from shared_msgs.go2 import BaseState

__all__ = ["run_closed_loop_trot", "run_estimator_in_the_loop", "LoopFellError"]

TICK = 0.002  # [s]


class LoopFellError(TandemError, RuntimeError):
    """The closed-loop trot fell, so the estimator figures would measure a fall."""


def run_closed_loop_trot(
    duration_s: float = 60.0,
    speed: float = 0.3,
    est_cfgs: dict[str, EstimatorConfig] | None = None,
    progress: Callable[[float], None] | None = None,
) -> dict[str, ScriptedRun]:
    """The locomotion stack's own trot at ``speed`` [m/s] for ``duration_s`` [s]; one estimator per
    entry of ``est_cfgs`` (name -> EstimatorConfig) observes the same go2/low_state stream (the
    controllers use the sim's base_state). Returns name -> ScriptedRun; raises LoopFellError on a fall."""
    est_cfgs = est_cfgs or {"default": EstimatorConfig()}
    cl = ClosedLoop()
    kin = LegKinematics()
    ests = {name: LinearKalmanEstimator(c, kin) for name, c in est_cfgs.items()}
    cfg = MotionCfg(motion="trot", duration_s=duration_s, speed=speed, warmup_s=3.0)
    n = int(round(duration_s / TICK))
    keys = ("ep", "ev", "tr", "bv", "bh", "um")
    cols: dict[str, dict[str, list[Any]]] = {name: {k: [] for k in keys} for name in ests}
    common: dict[str, list[Any]] = {k: [] for k in ("t", "tp", "tv", "ff")}
    for k in range(n):
        t = k * TICK
        cl.step(speed if t >= 1.5 else 0.0, 0.0)
        ls, tr = cl.out.low_state, cl.out.truth
        if tr.fell:
            raise LoopFellError(f"the closed-loop trot fell at t = {t:.2f} s (speed {speed} m/s)")
        inp = estimator_input(ls)
        for name, est in ests.items():
            t_c = time.perf_counter()
            e = est.update(inp)
            c = cols[name]
            for key, v in (
                ("ep", e.position),
                ("ev", e.lin_vel),
                ("tr", e.contact_trust),
                ("bv", e.leg_odometry_vel),
                ("bh", e.leg_odometry_height),
                ("um", (time.perf_counter() - t_c) * 1e3),
            ):
                c[key].append(np.array(v))
        for key, val in (("t", t + TICK), ("tp", tr.position), ("tv", tr.lin_vel), ("ff", ls.foot_force)):
            common[key].append(np.array(val))
        if progress is not None and k % 2500 == 0:
            progress(t)
    cm = {k: np.array(v) for k, v in common.items()}
    out = {}
    for name in ests:
        a = {k: np.array(v) for k, v in cols[name].items()}
        run = ScriptedRun(
            cfg, cm["t"], a["ep"], a["ev"], cm["tp"], cm["tv"], a["tr"], cm["ff"], a["bv"], a["bh"], a["um"]
        )
        run.metrics = metrics(run)
        run.metrics["motion"] = f"loco_trot[{name}]"
        run.metrics["height_err_mean_m"] = float(np.mean((run.est_pos - run.true_pos)[run.t >= cfg.warmup_s, 2]))
        out[name] = run
    return out


def run_estimator_in_the_loop(
    duration_s: float = 20.0, speed: float = 0.3, est_cfg: EstimatorConfig | None = None
) -> dict[str, Any]:
    """The locomotion stack's closed-loop trot at ``speed`` [m/s] with the controllers on **this
    estimator's** go2/base_state instead of the sim's (what the robot does). Returns the loop's
    metrics plus the estimator's errors against truth."""
    est = LinearKalmanEstimator(est_cfg or EstimatorConfig(), LegKinematics())
    errs: list[tuple[float, ...]] = []

    def estimated(o: TickOutputs) -> BaseState:
        e = est.update(estimator_input(o.low_state))
        if o.tick > 0:
            dv = e.lin_vel - np.asarray(o.truth.lin_vel)
            errs.append((o.t_ns * 1e-9, *dv, e.position[2] - np.asarray(o.truth.position)[2]))
        return BaseState(
            header=o.base_state.header,
            position=e.position,
            quat=e.quat,
            lin_vel=e.lin_vel,
            ang_vel=e.ang_vel,
            source="estimator",
        )

    cl = ClosedLoop(base_state=estimated)
    res = cl.run(LoopConfig(duration=duration_s, v=speed))
    m = res.metrics()
    a = np.array(errs)
    a = a[a[:, 0] >= 3.0]
    m.update(
        {
            "motion": "estimator_in_loop",
            "est_vel_rms_mps": float(np.sqrt(np.mean(np.sum(a[:, 1:4] ** 2, axis=1)))) if len(a) else float("nan"),
            "est_height_err_max_m": float(np.abs(a[:, 4]).max()) if len(a) else float("nan"),
        }
    )
    m.pop("segments", None)
    return m
