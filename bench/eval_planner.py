"""`tandem eval planner --scenario FILE [--json] [--plot DIR]`: the kinematic closed loop.

The Euler unicycle (3) driven by the blended command (20) of the planner, with the
scenario's simulated Boltzmann operator (4) commanding at 10 Hz and PGD (19) adapting
theta-hat. Prints a table (or one JSON object with --json); --plot writes PNGs in the
manner of Figs. 3-5 (it also runs the baseline for Fig. 4). Contacts and clearances are the
Go2's footprint's (services/go2_model/footprint.py, 0.70 x 0.31 m) against every cylinder and
wall at each 10 Hz step: ``contacts`` = steps with an overlap, ``collisions`` = contact
episodes, ``min_clearance_m`` = the smallest signed footprint-to-cylinder distance (negative
inside); ``min_obstacle_distance_m`` stays the base centre's distance to a cylinder centre.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from services.common.scenario import Scenario, load_scenario
from services.go2_model.footprint import FOOTPRINT
from services.planner.core.config import PlannerConfig, resolve_profile
from services.planner.core.errors import PlannerConfigError
from services.planner.core.models import BoltzmannOperator, unicycle_step
from services.planner.core.planner import SharedAutonomyPlanner
from services.planner.core.walls import room_walls, with_walls

__all__ = ["main", "run_closed_loop", "config_from_scenario"]


def config_from_scenario(sc: Scenario, **overrides: Any) -> PlannerConfig:
    """PlannerConfig with the scenario's [planner] values (and explicit overrides; None: keep)."""
    pl = sc.planner
    kw: dict[str, Any] = dict(
        mode=pl.mode,
        lambda_=pl.lambda_,
        theta0=tuple(pl.theta0),
        w=pl.w,
        d_th=pl.d_th,
        gamma=pl.gamma,
        horizon=pl.horizon,
        profile=pl.profile,
    )
    kw.update({k: v for k, v in overrides.items() if v is not None})
    return PlannerConfig(**kw)


def _operator(sc: Scenario, cfg: PlannerConfig) -> Callable[[Any, Any, Any], tuple[Any, bool]] | None:
    """The scenario's simulated operator as ``act(x, goal, obstacles) -> (u_h, deadman)`` (None: nobody)."""
    op = sc.operator
    if op.model == "boltzmann":
        b = BoltzmannOperator(
            theta=op.theta,
            beta=op.beta,
            seed=op.seed,
            ts=cfg.ts,
            d_th=cfg.d_th,
            v_max=cfg.v_max,
            omega_max=cfg.omega_max,
        )
        return lambda x, goal, obs: (np.array(b.act(x, goal, obs)), True)
    if op.model == "none":
        return None
    from services.teleop.core import make_driver

    d = make_driver(
        op.model,
        op.theta,
        op.beta,
        op.seed,
        cfg.v_max,
        cfg.omega_max,
        human=op,
        dt=cfg.ts,
        room=sc.world.size if sc.world.walls else None,
        goal_tolerance=sc.goal.tolerance,
    )

    def act(x: Any, goal: Any, obs: Any) -> tuple[Any, bool]:
        c = d.act(tuple(x), tuple(goal), obs)
        return np.array([c.v, c.omega]), bool(c.deadman)

    return act


def run_closed_loop(
    sc: Scenario, cfg: PlannerConfig, planner: SharedAutonomyPlanner | None = None, record: bool = False
) -> dict[str, Any]:
    """Run one scenario to the goal or the time limit; returns the metrics (and traces)."""
    cfg = resolve_profile(cfg)
    planner = planner or SharedAutonomyPlanner(cfg)
    if planner.cfg != cfg:
        raise PlannerConfigError(f"planner: built for {planner.cfg!r}, the run asks for {cfg!r}")
    planner.reset()
    op = _operator(sc, cfg)
    obs = sc.obstacles_array()
    goal = np.array(sc.goal.pose, float)
    x = np.array(sc.robot.start, float)
    sx, sy = sc.world.size[:2]
    walls = room_walls(sx, sy) if sc.world.walls else None
    min_wall = np.inf
    n_steps = int(round(sc.run.time_limit / cfg.ts))
    room = (sx, sy) if sc.world.walls else None
    tr: dict[str, list[Any]] = {
        k: []
        for k in (
            "t",
            "x",
            "u",
            "u_r",
            "u_h_meas",
            "u_h_pred",
            "theta",
            "dmin",
            "solve_ms",
            "adapting",
            "max_slack",
            "guarded",
        )
    }
    min_d, reached, t_goal, guarded = np.inf, False, None, 0
    contacts, collisions, in_contact, min_clear, min_wall_clear = 0, 0, False, np.inf, np.inf
    max_viol, max_slack = 0.0, 0.0
    for i in range(n_steps + 1):
        d = np.hypot(x[0] - obs[:, 0], x[1] - obs[:, 1]) if len(obs) else np.array([np.inf])
        min_d = min(min_d, float(np.min(d)))
        if walls is not None:
            min_wall = min(min_wall, float(min(x[0], x[1], sx - x[0], sy - x[1])))
        fp = FOOTPRINT.clearance(x[0], x[1], x[2], obs, room)  # the Go2's footprint: contacts and clearances
        min_clear, min_wall_clear = min(min_clear, fp.obstacle), min(min_wall_clear, fp.wall)
        touching = fp.obstacle_contact or fp.wall_contact
        contacts += int(touching)
        collisions += int(touching and not in_contact)
        in_contact = touching
        if np.hypot(*(x[:2] - goal[:2])) <= sc.goal.tolerance:
            reached, t_goal = True, i * cfg.ts
            break
        if i == n_steps:
            break
        if op is None:
            u_h, deadman = np.zeros(2), False
        else:
            u_h, deadman = op(x, goal, obs)
        st = planner.step(x, goal, with_walls(obs, x, walls, cfg), u_h, deadman=deadman)  # as the node does
        guarded += int(st.guarded)
        max_viol = max(max_viol, st.violation)
        max_slack = max(max_slack, st.max_slack)
        if record:
            for k, v in (
                ("t", i * cfg.ts),
                ("x", x.copy()),
                ("u", st.u),
                ("u_r", st.u_r),
                ("u_h_meas", u_h),
                ("u_h_pred", st.u_h_pred),
                ("theta", st.theta_hat),
                ("dmin", float(np.min(d))),
                ("adapting", st.adapting),
                ("max_slack", st.max_slack),
                ("guarded", st.guarded),
            ):
                tr[k].append(v)
        tr["solve_ms"].append(st.solve_ms)
        x = unicycle_step(x, st.u, cfg.ts)
    sm = np.array(tr["solve_ms"]) if tr["solve_ms"] else np.zeros(1)
    out = {
        "scenario": sc.name,
        "mode": cfg.mode,
        "lambda": cfg.blend,
        "reached": reached,
        "time_to_goal_s": t_goal,
        "final_goal_distance_m": float(np.hypot(*(x[:2] - goal[:2]))),
        "min_obstacle_distance_m": min_d,
        "min_wall_distance_m": min_wall if np.isfinite(min_wall) else None,
        "contacts": contacts,
        "collisions": collisions,
        "min_clearance_m": float(min_clear) if np.isfinite(min_clear) else None,
        "min_wall_clearance_m": float(min_wall_clear) if np.isfinite(min_wall_clear) else None,
        "solve_ms": {
            "median": float(np.median(sm)),
            "p95": float(np.percentile(sm, 95)),
            "p99": float(np.percentile(sm, 99)),
            "max": float(np.max(sm)),
        },
        "failed_solves": planner.failed_solves,
        "theta_hat_final": [float(v) for v in planner.theta],
        "n_decision_variables": planner.n_decision_variables,
        "guarded_steps": guarded,
        "max_constraint_violation": max_viol,
        "max_slack": max_slack,
        "solver": cfg.solver,
    }
    if record:
        out["trace"] = tr
    return out


def _plot(shared: dict, baseline: dict, out_dir: Path, name: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    tr = shared["trace"]
    t = np.array(tr["t"])
    um, up = np.array(tr["u_h_meas"]), np.array(tr["u_h_pred"])
    bt = baseline["trace"]
    fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for j, lab in enumerate(("v^H [m/s]", "omega^H [rad/s]")):
        ax[j].plot(t, um[:, j], label="measured (shared)")
        ax[j].plot(t, up[:, j], "--", label="predicted (Boltzmann, shared)")
        ax[j].plot(bt["t"], np.array(bt["u_h_meas"])[:, j], alpha=0.6, label="measured (baseline)")
        ax[j].set_ylabel(lab)
    ax[0].legend(fontsize=7)
    ax[1].set_xlabel("t [s]")
    fig.suptitle(f"Fig. 3 style: human velocities, {name}")
    files.append(str(out_dir / f"{name}_fig3_human_velocities.png"))
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, tr["dmin"], label="shared autonomy")
    ax.plot(bt["t"], bt["dmin"], label="baseline (human alone)")
    ax.axhline(0.5, ls=":", c="k", label="d_th")
    ax.axhline(0.125 + FOOTPRINT.width / 2, ls="--", c="r", label="footprint contact, side-on (r + 0.155 m)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("min distance [m]")
    ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 4 style: minimum obstacle distance, {name}")
    files.append(str(out_dir / f"{name}_fig4_min_distance.png"))
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    th = np.array(tr["theta"])
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for j, lab in enumerate(("theta1_xy", "theta1_yaw", "theta2", "theta3")):
        ax.plot(t, th[:, j], label=lab)
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 5 style: theta-hat, {name}")
    files.append(str(out_dir / f"{name}_fig5_theta_hat.png"))
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    xs, xb = np.array(tr["x"]), np.array(bt["x"])
    fig, ax = plt.subplots(figsize=(8, 5.5))
    ax.plot(xs[:, 0], xs[:, 1], label="shared")
    ax.plot(xb[:, 0], xb[:, 1], label="baseline")
    for o in shared["obstacles"]:
        ax.add_patch(plt.Circle(o[:2], o[2], color="k"))
        ax.add_patch(plt.Circle(o[:2], 0.5, fill=False, ls=":", color="gray"))
    ax.plot(*shared["goal"][:2], "r*", ms=12)
    ax.set_aspect("equal")
    ax.legend(fontsize=7)
    files.append(str(out_dir / f"{name}_paths.png"))
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    return files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem eval planner", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", required=True, help="scenario TOML file or shipped name (lab_gA, ...)")
    ap.add_argument("--mode", choices=("shared", "baseline", "autonomy"), help="override planner.mode")
    ap.add_argument(
        "--profile",
        choices=("tandem", "paper"),
        default=None,
        help="planner profile (default: the scenario's): paper = the paper's formulation and IPOPT alone",
    )
    ap.add_argument("--solver", choices=("rti", "rti_hpipm", "ipopt"), default="rti")
    ap.add_argument("--sqp-iters", type=int, default=None)
    ap.add_argument("--reference", choices=("path", "goal"), default=None, help="x_ref design (default: path)")
    ap.add_argument("--no-guard", action="store_true", help="paper formulation only: no inner barrier, no guard")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    ap.add_argument("--plot", type=Path, help="write Fig. 3-5 style PNGs into this directory")
    a = ap.parse_args(argv)
    sc = load_scenario(a.scenario)
    extra = {"hard_barrier": False, "command_guard": False} if a.no_guard else {}
    cfg = config_from_scenario(
        sc, mode=a.mode, profile=a.profile, solver=a.solver, sqp_iters=a.sqp_iters, reference=a.reference, **extra
    )
    planner = SharedAutonomyPlanner(cfg)
    res = run_closed_loop(sc, cfg, planner, record=a.plot is not None)
    if a.plot is not None:
        bcfg = replace(cfg, mode="baseline")
        base = run_closed_loop(sc, bcfg, SharedAutonomyPlanner(bcfg), record=True)
        res["obstacles"], res["goal"] = sc.obstacles_array().tolist(), list(sc.goal.pose)
        res["plots"] = _plot(res, base, a.plot, sc.name)
        res["baseline_min_obstacle_distance_m"] = base["min_obstacle_distance_m"]
        res.pop("trace")
        res.pop("obstacles")
        res.pop("goal")
    if a.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:28s} {v}")
    return 0 if res["reached"] and res["contacts"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
