"""The SRB planner of the project's Go2 model (services/go2_model)."""

from __future__ import annotations

from dataclasses import replace

from services.go2_model import hip_offsets, home_q_pin, load_pinocchio_model

from .planner import PlannerConfig, SRBPlanner
from .srb_model import srb_params_from_pinocchio

__all__ = ["make_planner"]


def make_planner(cfg: PlannerConfig | None = None) -> SRBPlanner:
    """SRB planner with go2_model's mass, composite inertia and CoM offset at the stand
    (base at ``cfg.height``) and its hip offsets."""
    model, _ = load_pinocchio_model()
    cfg = cfg or PlannerConfig()
    params, c_b = srb_params_from_pinocchio(model, home_q_pin(cfg.height))
    cfg = replace(cfg, hip_offsets=hip_offsets(), com_offset=(float(c_b[0]), float(c_b[1]), float(c_b[2])))
    return SRBPlanner(cfg, params)
