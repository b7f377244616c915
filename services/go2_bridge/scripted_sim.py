"""Scripted motions of the MuJoCo Go2 (services.sim_bridge SimCore) to test the estimator.

Until the locomotion stack trots, two scripted motions give the estimator real contact
dynamics, IMU and foot-force signals with known truth:

* ``sway``: all four feet planted, the base swayed (x, y, z sinusoids) by joint PD targets
  from inverse kinematics (kp 60, kd 5); the robot stands on its own.
* ``trot``: a diagonal trot (period 0.4 s, duty 0.5, 6 cm foot lift) walking forward at
  ``speed`` by joint PD targets from inverse kinematics about a scripted base path. An open
  loop trot does not balance, so a **support** (a spring-damper on the base towards the
  scripted pose, like a gantry, via MuJoCo ``xfrc_applied``) keeps it upright; the legs
  still carry the weight in stance, touch down, roll and slip under MuJoCo's contact model.
  The support carries no weight at the nominal pose (no gravity compensation).

``run_scripted`` steps SimCore, feeds each go2/low_state to the estimator and returns the
per-tick estimate and truth.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from shared_msgs.codec import Header
from shared_msgs.go2 import LowCmd

from .core.estimator import EstimatorConfig, EstimatorInput, LinearKalmanEstimator
from .core.kinematics import LegKinematics

__all__ = ["MotionCfg", "ScriptedRun", "run_scripted", "leg_ik"]


@dataclass(frozen=True)
class MotionCfg:
    motion: str = "trot"  # "trot" | "sway"
    duration_s: float = 10.0  # [s]
    speed: float = 0.3  # trot forward speed [m/s]
    period_s: float = 0.4  # gait period [s]
    lift: float = 0.06  # swing foot lift [m]
    height: float = 0.27  # scripted base height [m]
    kp: float = 60.0  # joint PD [N*m/rad]
    kd: float = 3.0  # [N*m*s/rad]
    support_kp: float = 3000.0  # base support spring in y and z, trot only [N/m]
    support_kd: float = 150.0  # [N*s/m]
    support_kp_x: float = 3000.0  # along the walking direction (0: the legs alone propel the base,
    support_kd_x: float = 150.0  # which then slip and reach ~0.12 m/s only) [N/m], [N*s/m]
    support_kr: float = 300.0  # [N*m/rad]
    support_kw: float = 15.0  # [N*m*s/rad]
    seed: int = 0
    warmup_s: float = 1.0  # excluded from the metrics [s]

    def __post_init__(self) -> None:
        if self.motion not in ("trot", "sway"):
            raise ValueError(f"motion must be 'trot' or 'sway', got {self.motion!r}")
        if self.duration_s <= self.warmup_s:
            raise ValueError("duration_s must exceed warmup_s")


@dataclass
class ScriptedRun:
    cfg: MotionCfg
    t: np.ndarray
    est_pos: np.ndarray
    est_vel: np.ndarray
    true_pos: np.ndarray
    true_vel: np.ndarray
    trust: np.ndarray
    foot_force: np.ndarray
    base_vel: np.ndarray  # baseline: leg odometry alone (no filter, no IMU)
    base_height: np.ndarray
    update_ms: np.ndarray  # estimator update compute time per tick [ms]
    metrics: dict = field(default_factory=dict)


def leg_ik(kin: LegKinematics, targets: np.ndarray, q0: np.ndarray, iters: int = 20) -> np.ndarray:
    """Joint angles (12,) putting each foot centre at ``targets`` (4, 3) in the base frame."""
    import pinocchio as pin

    q = np.array(q0, float)
    model, data = kin.model, kin.data
    qq = pin.neutral(model)
    for _ in range(iters):
        qq[7:] = q
        pin.forwardKinematics(model, data, qq)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, qq)
        err_max = 0.0
        for i, fid in enumerate(kin.frame_ids):
            e = targets[i] - data.oMf[fid].translation
            err_max = max(err_max, float(np.abs(e).max()))
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3, 6 + 3 * i : 9 + 3 * i]
            q[3 * i : 3 * i + 3] += np.linalg.solve(J.T @ J + 1e-6 * np.eye(3), J.T @ e)
        if err_max < 1e-9:
            break
    return q


def _nominal_feet(kin: LegKinematics, height: float) -> np.ndarray:
    from services.go2_model import HOME_JOINT_ANGLES

    p = kin(HOME_JOINT_ANGLES, np.zeros(12)).p_foot.copy()
    p[:, 2] = -height + kin.foot_radius  # sphere centre one radius above the floor
    return p


def _trot_table(kin: LegKinematics, cfg: MotionCfg, tick_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Joint targets over one gait period (periodic in the base frame)."""
    from services.go2_model import HOME_JOINT_ANGLES

    n = int(round(cfg.period_s / tick_s))
    nom = _nominal_feet(kin, cfg.height)
    step = cfg.speed * cfg.period_s / 2  # distance the base moves during one stance
    phase_off = np.array([0.0, 0.5, 0.5, 0.0])  # FR+RL, FL+RR
    qs = np.empty((n, 12))
    q = HOME_JOINT_ANGLES.copy()
    for k in range(n):
        s = k / n
        tg = nom.copy()
        for i in range(4):
            ph = (s + phase_off[i]) % 1.0
            if ph < 0.5:  # stance: foot moves back relative to the base
                u = ph / 0.5
                tg[i, 0] += step / 2 - step * u
            else:  # swing: forward, lifted
                u = (ph - 0.5) / 0.5
                tg[i, 0] += -step / 2 + step * (0.5 - 0.5 * math.cos(math.pi * u))
                tg[i, 2] += cfg.lift * math.sin(math.pi * u)
        q = leg_ik(kin, tg, q, iters=30 if k == 0 else 8)
        qs[k] = q
    dqs = (np.roll(qs, -1, axis=0) - np.roll(qs, 1, axis=0)) / (2 * tick_s)
    return qs, dqs


def _sway_targets(kin: LegKinematics, cfg: MotionCfg, t: float, q0: np.ndarray) -> np.ndarray:
    nom = _nominal_feet(kin, cfg.height)
    off = np.array(
        [
            0.02 * math.sin(2 * math.pi * 0.4 * t),
            0.03 * math.sin(2 * math.pi * 0.5 * t),
            0.025 * math.sin(2 * math.pi * 0.7 * t),
        ]
    )
    return leg_ik(kin, nom - off, q0, iters=4)


def calibrate_foot_compliance(duration_s: float = 4.0) -> dict:
    """Foot sink per newton of the simulated contact, from the scripted *sway* (not the trot).

    Fits (foot sphere bottom height) = -c F + z0 over the stance samples of MuJoCo's touch
    force and foot site height (both from the same forward pass). On the robot the same
    figure comes from the rubber feet: measure the base height standing on four and on
    three legs. Returns {"foot_compliance": c [m/N], "offset_m": z0, "samples": n}.
    """
    import mujoco

    captured = []
    from services.sim_bridge.core import SimCore

    orig = SimCore.step

    def step(self, low_cmd=None, cmd_vel=None):
        out = orig(self, low_cmd, cmd_vel)
        m, d = self.m, self.d
        for i, leg in enumerate(("FR", "FL", "RR", "RL")):
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot")
            captured.append((d.sensordata[self._touch_adr[i]], d.site_xpos[sid][2] - self.params.foot_radius))
        return out

    SimCore.step = step
    try:
        run_scripted(MotionCfg(motion="sway", duration_s=duration_s))
    finally:
        SimCore.step = orig
    a = np.array(captured)
    a = a[a[:, 0] > 5.0]
    slope, z0 = np.polyfit(a[:, 0], a[:, 1], 1)
    return {"foot_compliance": float(max(0.0, -slope)), "offset_m": float(z0), "samples": int(len(a))}


def run_scripted(
    cfg: MotionCfg = MotionCfg(), est_cfg: EstimatorConfig = EstimatorConfig(), progress=None
) -> ScriptedRun:
    """Run one scripted motion in MuJoCo with the estimator on go2/low_state; metrics vs truth."""
    import mujoco

    from services.sim_bridge.core import LidarCfg, SimCfg, SimCore

    sim = SimCore(None, SimCfg(lidar=LidarCfg(enabled=False), seed=cfg.seed))
    tick_s = sim.cfg.tick_s
    kin = LegKinematics()
    est = LinearKalmanEstimator(est_cfg, kin)
    n = int(round(cfg.duration_s / tick_s))
    base_id = mujoco.mj_name2id(sim.m, mujoco.mjtObj.mjOBJ_BODY, "base")
    if cfg.motion == "trot":
        table_q, table_dq = _trot_table(kin, cfg, tick_s)
    q_prev = sim.d.qpos[7:].copy()
    out_t = np.empty(n)
    ep, ev, tp, tv = (np.empty((n, 3)) for _ in range(4))
    tr, ff = np.empty((n, 4)), np.empty((n, 4))
    bv, bh, um = np.empty((n, 3)), np.empty(n), np.empty(n)
    ramp = 0.5  # [s] blend from the start pose into the motion
    x0 = sim.d.qpos[0:3].copy()
    q_start = sim.d.qpos[7:].copy()
    for k in range(n):
        t = k * tick_s
        a = min(1.0, t / ramp)
        if cfg.motion == "trot":
            j = k % len(table_q)
            q_des = (1 - a) * q_start + a * table_q[j]
            dq_des = a * table_dq[j]
            # support: spring-damper towards the scripted base pose
            t_move = max(0.0, t - ramp)
            p_ref = np.array([x0[0] + cfg.speed * t_move, x0[1], cfg.height])
            v_ref = np.array([cfg.speed if t > ramp else 0.0, 0.0, 0.0])
            d = sim.d
            kp_s = np.array([cfg.support_kp_x, cfg.support_kp, cfg.support_kp])
            kd_s = np.array([cfg.support_kd_x, cfg.support_kd, cfg.support_kd])
            f = kp_s * (p_ref - d.qpos[0:3]) + kd_s * (v_ref - d.qvel[0:3])
            w, x, y, z = d.qpos[3:7]
            rot_err = -2.0 * np.array([x, y, z]) * math.copysign(1.0, w)  # small-angle, to identity
            R = np.array(d.xmat[base_id]).reshape(3, 3)
            tq = cfg.support_kr * rot_err - cfg.support_kw * (R @ d.qvel[3:6])
            d.xfrc_applied[base_id, 0:3] = f
            d.xfrc_applied[base_id, 3:6] = tq
        else:
            q_des = _sway_targets(kin, cfg, t, q_prev)
            q_des = (1 - a) * q_start + a * q_des
            dq_des = (q_des - q_prev) / tick_s if k else np.zeros(12)
            q_prev = q_des
        cmd = LowCmd(
            header=Header(stamp_ns=k * sim.tick_ns, seq=k, source="scripted"),
            q=q_des,
            dq=dq_des,
            kp=np.full(12, cfg.kp),
            kd=np.full(12, cfg.kd),
            tau=np.zeros(12),
        )
        o = sim.step(cmd)
        ls = o.low_state
        t_c = time.perf_counter()
        e = est.update(EstimatorInput(ls.q, ls.dq, ls.imu_quat, ls.gyro, ls.accel, ls.foot_force))
        um[k] = (time.perf_counter() - t_c) * 1e3
        bv[k], bh[k] = e.leg_odometry_vel, e.leg_odometry_height
        out_t[k] = o.t_ns * 1e-9
        ep[k], ev[k] = e.position, e.lin_vel
        tp[k], tv[k] = o.truth.position, o.truth.lin_vel
        tr[k], ff[k] = e.contact_trust, ls.foot_force
        if progress is not None and k % 2500 == 0:
            progress(k * tick_s)
    run = ScriptedRun(cfg, out_t, ep, ev, tp, tv, tr, ff, bv, bh, um)
    run.metrics = metrics(run)
    return run


def metrics(run: ScriptedRun) -> dict:
    m = run.t >= run.cfg.warmup_s
    dv = run.est_vel[m] - run.true_vel[m]
    dz = run.est_pos[m, 2] - run.true_pos[m, 2]
    return {
        "motion": run.cfg.motion,
        "duration_s": run.cfg.duration_s,
        "samples": int(m.sum()),
        "vel_rms_mps": float(np.sqrt(np.mean(np.sum(dv**2, axis=1)))),
        "vel_rms_xyz_mps": [float(x) for x in np.sqrt(np.mean(dv**2, axis=0))],
        "height_err_rms_m": float(np.sqrt(np.mean(dz**2))),
        "height_err_max_m": float(np.abs(dz).max()),
        "true_speed_mean_mps": float(np.mean(np.linalg.norm(run.true_vel[m, :2], axis=1))),
        "true_height_mean_m": float(run.true_pos[m, 2].mean()),
        "xy_drift_m": float(
            np.linalg.norm(
                (run.est_pos[m][-1] - run.est_pos[m][0])[:2] - (run.true_pos[m][-1] - run.true_pos[m][0])[:2]
            )
        ),
        "stance_fraction": float((run.trust[m] > 0.5).mean()),
        "baseline": "leg odometry alone (trust-weighted stance-foot velocity and height, no filter, no IMU)",
        "baseline_vel_rms_mps": _nanrms(run.base_vel[m] - run.true_vel[m]),
        "baseline_height_err_max_m": float(np.nanmax(np.abs(run.base_height[m] - run.true_pos[m, 2]))),
        "update_ms_median": float(np.median(run.update_ms)),
        "update_ms_p99": float(np.percentile(run.update_ms, 99)),
    }


def _nanrms(d: np.ndarray) -> float:
    ok = np.isfinite(d).all(axis=1)
    return float(np.sqrt(np.mean(np.sum(d[ok] ** 2, axis=1))))


def run_closed_loop_trot(
    duration_s: float = 60.0, speed: float = 0.3, est_cfgs: dict | None = None, progress=None
) -> dict:
    """The locomotion stack's own trot (services.wbc.closed_loop: SimCore + SRB NMPC + WBC, in
    process) at ``speed``; one estimator per entry of ``est_cfgs`` (name -> EstimatorConfig)
    observes the same go2/low_state stream (the controllers use the sim's base_state, so this
    measures the estimator, not the estimator in the loop). Returns name -> ScriptedRun."""
    from services.wbc.closed_loop import ClosedLoop

    est_cfgs = est_cfgs or {"default": EstimatorConfig()}
    cl = ClosedLoop()
    kin = LegKinematics()
    ests = {name: LinearKalmanEstimator(c, kin) for name, c in est_cfgs.items()}
    cfg = MotionCfg(motion="trot", duration_s=duration_s, speed=speed, warmup_s=3.0)
    n = int(round(duration_s / 0.002))
    keys = ("ep", "ev", "tr", "bv", "bh", "um")
    cols = {name: {k: [] for k in keys} for name in ests}
    common = {k: [] for k in ("t", "tp", "tv", "ff")}
    for k in range(n):
        t = k * 0.002
        cl.step(speed if t >= 1.5 else 0.0, 0.0)
        ls, tr = cl.out.low_state, cl.out.truth
        if tr.fell:
            raise RuntimeError(f"the closed-loop trot fell at t = {t:.2f} s")
        inp = EstimatorInput(ls.q, ls.dq, ls.imu_quat, ls.gyro, ls.accel, ls.foot_force)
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
        for key, v in (("t", t + 0.002), ("tp", tr.position), ("tv", tr.lin_vel), ("ff", ls.foot_force)):
            common[key].append(np.array(v))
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
    duration_s: float = 20.0, speed: float = 0.3, est_cfg: EstimatorConfig = EstimatorConfig()
) -> dict:
    """The locomotion stack's closed-loop trot with the controllers on **this estimator's**
    go2/base_state instead of the sim's (what the robot does). Returns the loop's metrics plus
    the estimator's errors against truth."""
    from services.wbc.closed_loop import ClosedLoop, LoopConfig
    from shared_msgs.go2 import BaseState

    cl = ClosedLoop()
    est = LinearKalmanEstimator(est_cfg, LegKinematics())
    errs = []
    orig = cl.core.step

    def feed(ls):
        return est.update(EstimatorInput(ls.q, ls.dq, ls.imu_quat, ls.gyro, ls.accel, ls.foot_force))

    def step(low_cmd=None, cmd_vel=None):
        o = orig(low_cmd, cmd_vel)
        e = feed(o.low_state)
        o.base_state = BaseState(
            header=o.base_state.header,
            position=e.position,
            quat=e.quat,
            lin_vel=e.lin_vel,
            ang_vel=e.ang_vel,
            source="estimator",
        )
        errs.append((o.t_ns * 1e-9, *(e.lin_vel - o.truth.lin_vel), e.position[2] - o.truth.position[2]))
        return o

    cl.core.step = step
    e0 = feed(cl.out.low_state)
    cl.out.base_state = BaseState(
        header=cl.out.base_state.header,
        position=e0.position,
        quat=e0.quat,
        lin_vel=e0.lin_vel,
        ang_vel=e0.ang_vel,
        source="estimator",
    )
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
