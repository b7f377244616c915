"""Pure core of the planner: models (3)-(6), CBF (7)-(11), NMPC (13), adaptation (14)-(19), blending (20).

File by file: services/planner/README.md.
"""

from .adaptation import is_commanding, pgd_cost, pgd_gradient, pgd_update, project_theta
from .blending import blend, guard_command, saturate
from .config import MODES, PlannerConfig, blend_weight
from .errors import PlannerBuildError, PlannerConfigError, PlannerError, PlannerInputError
from .models import (
    BoltzmannOperator,
    boltzmann_log_density,
    human_action_residual,
    human_residual_jacobians,
    human_value,
    predicted_human_action,
    unicycle_step,
)
from .nmpc import NlpBounds, NlpLayout, NmpcProblem, build_nmpc, pack_obstacles, reference_trajectory
from .planner import NlpSolve, PlanStep, SharedAutonomyPlanner, shift_solution
from .rti_native import NativeRtiSolver
from .solvers import IpoptSolver, RtiSolver, SolveResult, constraint_violation

__all__ = [
    "BoltzmannOperator",
    "IpoptSolver",
    "MODES",
    "NativeRtiSolver",
    "NlpBounds",
    "NlpLayout",
    "NlpSolve",
    "NmpcProblem",
    "PlanStep",
    "PlannerBuildError",
    "PlannerConfig",
    "PlannerConfigError",
    "PlannerError",
    "PlannerInputError",
    "RtiSolver",
    "SharedAutonomyPlanner",
    "SolveResult",
    "blend",
    "blend_weight",
    "boltzmann_log_density",
    "build_nmpc",
    "constraint_violation",
    "guard_command",
    "human_action_residual",
    "human_residual_jacobians",
    "human_value",
    "is_commanding",
    "pack_obstacles",
    "pgd_cost",
    "pgd_gradient",
    "pgd_update",
    "predicted_human_action",
    "project_theta",
    "reference_trajectory",
    "saturate",
    "shift_solution",
    "unicycle_step",
]
