"""The whole-body controller of the project's Go2 model (services/go2_model)."""

from __future__ import annotations

from services.go2_model import hip_offsets, load_pinocchio_model

from .controller import WBCConfig, WholeBodyController

__all__ = ["make_wbc"]


def make_wbc(cfg: WBCConfig | None = None) -> WholeBodyController:
    """WBC on go2_model's Pinocchio model, its foot frames and hip offsets."""
    model, feet = load_pinocchio_model()
    return WholeBodyController(model, feet, cfg, hip_offsets=hip_offsets())
