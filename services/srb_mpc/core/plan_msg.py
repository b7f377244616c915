"""PlanData <-> shared_msgs.LocoPlan (the wire form of the plan, ``loco/plan``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from shared_msgs import Header, LocoPlan

from . import gait as G
from .errors import SRBMPCError
from .plan import PlanData, SRBSolution

__all__ = ["plan_to_msg", "plan_from_msg"]


def plan_to_msg(p: PlanData, failures: int = 0) -> LocoPlan:
    gc, gs = p.gait_cfg, p.gait
    return LocoPlan(
        header=Header(),
        t0_ns=int(round(p.t0 * 1e9)),
        dt=float(p.dt),
        base_pos=np.ascontiguousarray(p.base_pos, dtype="<f8"),
        base_rpy=np.ascontiguousarray(p.base_rpy, dtype="<f8"),
        base_vel=np.ascontiguousarray(p.base_vel, dtype="<f8"),
        base_omega=np.ascontiguousarray(p.base_omega, dtype="<f8"),
        grf=np.ascontiguousarray(p.grf, dtype="<f8"),
        contact=np.ascontiguousarray(p.contact, dtype="|u1"),
        footholds=np.ascontiguousarray(p.footholds, dtype="<f8"),
        gait_phase=float(gs.phase),
        gait_period=float(gc.period),
        cmd_v=float(p.cmd_v),
        cmd_omega=float(p.cmd_omega),
        gait_mode=gs.mode,
        gait_duty=float(gc.duty),
        gait_offsets=np.asarray(gc.offsets, dtype="<f8"),
        gait_locked=np.asarray(gs.locked, dtype="|u1"),
        swing_height=float(gc.swing_height),
        height_ref=float(p.height_ref),
        solve_ms=float(p.solution.solve_ms),
        found=bool(p.solution.found),
        failures=int(failures),
    )


def plan_from_msg(m: LocoPlan, gait_defaults: G.GaitConfig | None = None) -> PlanData:
    """Rebuild the plan; gait parameters not on the wire (Raibert gain, ...) come from ``gait_defaults``."""
    modes = {mode: mode for mode in G.GAIT_MODES}
    if m.gait_mode not in modes:
        raise SRBMPCError.choice("LocoPlan.gait_mode", m.gait_mode, G.GAIT_MODES)
    locked = tuple(bool(x) for x in np.asarray(m.gait_locked))
    if len(locked) != 4:
        raise SRBMPCError(f"LocoPlan.gait_locked: needs 4 flags (FR FL RR RL), got {len(locked)}")
    base = gait_defaults or G.GaitConfig()
    gc = replace(
        base,
        period=float(m.gait_period),
        duty=float(m.gait_duty),
        offsets=tuple(float(x) for x in np.asarray(m.gait_offsets)),
        swing_height=float(m.swing_height),
    )
    gs = G.GaitState(phase=float(m.gait_phase), mode=modes[m.gait_mode], locked=locked)
    sol = SRBSolution(  # what the wire carries of the solve: found and its time
        x=np.zeros((0, 12)),
        u=np.asarray(m.grf),
        found=bool(m.found),
        status="",
        iterations=0,
        solve_ms=float(m.solve_ms),
    )
    return PlanData(
        t0=m.t0_ns * 1e-9,
        dt=float(m.dt),
        base_pos=np.asarray(m.base_pos),
        base_rpy=np.asarray(m.base_rpy),
        base_vel=np.asarray(m.base_vel),
        base_omega=np.asarray(m.base_omega),
        grf=np.asarray(m.grf),
        contact=np.asarray(m.contact),
        footholds=np.asarray(m.footholds),
        gait=gs,
        gait_cfg=gc,
        cmd_v=float(m.cmd_v),
        cmd_omega=float(m.cmd_omega),
        height_ref=float(m.height_ref),
        solution=sol,
    )
