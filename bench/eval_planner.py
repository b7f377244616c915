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
import math
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from bench.report import failure_sentences, quantity_table
from deploy.progress import Progress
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


def _operator(sc: Scenario, cfg: PlannerConfig) -> BoltzmannOperator | None:
    op = sc.operator
    if op.model == "boltzmann":
        return BoltzmannOperator(
            theta=op.theta,
            beta=op.beta,
            seed=op.seed,
            ts=cfg.ts,
            d_th=cfg.d_th,
            v_max=cfg.v_max,
            omega_max=cfg.omega_max,
        )
    if op.model == "none":
        return None
    raise SystemExit(
        f"tandem eval planner: {PlannerConfigError.choice('operator.model', op.model, ('boltzmann', 'none'))}"
    )


def run_closed_loop(
    sc: Scenario,
    cfg: PlannerConfig,
    planner: SharedAutonomyPlanner | None = None,
    record: bool = False,
    on_step: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Run one scenario to the goal or the time limit; returns the metrics (and traces).

    ``on_step(i, n_steps)`` is called after each 10 Hz step (progress displays)."""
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
            "takeover",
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
            u_h, deadman = np.array(op.act(x, goal, obs)), True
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
                ("takeover", st.takeover),
            ):
                tr[k].append(v)
        tr["solve_ms"].append(st.solve_ms)
        x = unicycle_step(x, st.u, cfg.ts)
        if on_step is not None:
            on_step(i + 1, n_steps)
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

    from services.recorder.plot import THETA_MEANING, mark_events

    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    tr = shared["trace"]
    t = np.array(tr["t"])
    ev = _events(t, np.array(tr["adapting"], bool), np.array(tr["guarded"], bool), np.array(tr["takeover"], bool))
    um, up = np.array(tr["u_h_meas"]), np.array(tr["u_h_pred"])
    bt = baseline["trace"]
    fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for j, lab in enumerate(("forward speed v^H [m/s]", "yaw rate omega^H [rad/s]")):
        ax[j].plot(t, um[:, j], label="measured (shared)")
        ax[j].plot(t, up[:, j], "--", label="predicted (Boltzmann, shared)")
        ax[j].plot(bt["t"], np.array(bt["u_h_meas"])[:, j], alpha=0.6, label="measured (baseline)")
        ax[j].set_ylabel(lab, fontsize=8)
        mark_events(ax[j], ev, legend=j == 0)
    ax[0].legend(fontsize=7)
    ax[1].set_xlabel("simulated time t [s]")
    fig.suptitle(f"Fig. 3 style: human velocities, {name}")
    files.append(str(out_dir / f"{name}_fig3_human_velocities.png"))
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, tr["dmin"], label="shared autonomy")
    ax.plot(bt["t"], bt["dmin"], label="baseline (human alone)")
    ax.axhline(0.5, ls=":", c="k", label="d_th: the CBF's keep-out distance")
    ax.axhline(0.125 + FOOTPRINT.width / 2, ls="--", c="r", label="footprint contact, side-on (r + 0.155 m)")
    mark_events(ax, ev)
    ax.set_xlabel("simulated time t [s]")
    ax.set_ylabel("base centre to nearest\nobstacle centre [m]", fontsize=8)
    ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 4 style: minimum obstacle distance, {name}")
    files.append(str(out_dir / f"{name}_fig4_min_distance.png"))
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    th = np.array(tr["theta"])
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for j, lab in enumerate(THETA_MEANING):
        ax.plot(t, th[:, j], label=lab)
    mark_events(ax, ev)
    ax.set_xlabel("simulated time t [s]")
    ax.set_ylabel("estimated weight theta-hat [-]", fontsize=8)
    ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 5 style: theta-hat, {name}")
    files.append(str(out_dir / f"{name}_fig5_theta_hat.png"))
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    xs, xb = np.array(tr["x"]), np.array(bt["x"])
    fig, ax = plt.subplots(figsize=(8, 5.5))
    ax.plot(xs[:, 0], xs[:, 1], label="shared")
    ax.plot(xb[:, 0], xb[:, 1], label="baseline")
    for o in shared["obstacles"]:
        ax.add_patch(plt.Circle(o[:2], o[2], color="k"))
        ax.add_patch(plt.Circle(o[:2], 0.5, fill=False, ls=":", color="gray"))
    ax.plot(*shared["goal"][:2], "r*", ms=12, label="goal")
    g = xs[np.array(tr["guarded"], bool)] if len(tr["guarded"]) else np.zeros((0, 3))
    if len(g):
        ax.plot(g[:, 0], g[:, 1], "x", color="tab:orange", label=f"guard fired, shared ({len(g)} steps)")
    ax.set_aspect("equal")
    ax.set_xlabel("x, room frame [m]")
    ax.set_ylabel("y, room frame [m]")
    ax.set_title(f"{name}: paths from above; black discs obstacles, grey dotted their d_th = 0.5 m", fontsize=9)
    ax.legend(fontsize=7)
    files.append(str(out_dir / f"{name}_paths.png"))
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return files


def _events(t: Any, adapting: Any, guarded: Any, takeover: Any) -> dict[str, Any]:
    """The closed loop's events in :func:`services.recorder.plot.mark_events`' form: adaptation paused
    (no PGD step), guard takeovers and interventions (no deadline misses: one process, no deadlines)."""
    from services.recorder.plot import _spans

    return {
        "pauses": _spans(t, ~adapting) if t.size else [],
        "takeovers": _spans(t, takeover) if t.size else [],
        "guard_t": t[guarded],
        "misses": [],
    }


UNITS = {
    "scenario": ("scenario", ""),
    "mode": ("planner mode", ""),
    "lambda": ("blend weight lambda of (20)", ""),
    "reached": ("goal reached", ""),
    "time_to_goal_s": ("time to the goal", "s"),
    "final_goal_distance_m": ("final distance to the goal", "m"),
    "min_obstacle_distance_m": ("min base centre to obstacle centre", "m"),
    "min_wall_distance_m": ("min base centre to a wall", "m"),
    "contacts": ("footprint contact steps (10 Hz)", "steps"),
    "collisions": ("collisions (contact onsets)", "count"),
    "min_clearance_m": ("min footprint clearance to an obstacle", "m"),
    "min_wall_clearance_m": ("min footprint clearance to a wall", "m"),
    "solve_ms": ("solve time (wall)", "ms"),
    "failed_solves": ("failed solves", "count"),
    "theta_hat_final": ("final theta-hat (theta1_xy, theta1_yaw, theta2, theta3)", ""),
    "n_decision_variables": ("NLP decision variables", "count"),
    "guarded_steps": ("steps the command guard cut v", "steps"),
    "max_constraint_violation": ("max constraint violation of the NLP", ""),
    "max_slack": ("max CBF slack delta", ""),
    "solver": ("solver", ""),
    "baseline_min_obstacle_distance_m": ("baseline: min centre distance to an obstacle", "m"),
}

FAILURES = {
    "contacts": "{n} steps with the footprint touching an obstacle or a wall: the run is not collision-free.",
    "collisions": "{n} separate collisions (contact onsets).",
    "failed_solves": "{n} solves failed: the planner applied its shifted last good plan (then stops after "
    "repeated failures).",
    "guarded_steps": "{n} steps the command guard cut the forward speed at an obstacle's inner barrier "
    "(not a failure in itself: the operator or the plan pushed toward an obstacle).",
}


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
    limit_s = int(math.ceil(sc.run.time_limit))
    runs = 2 if a.plot is not None else 1
    with Progress(total=runs * limit_s, label="eval planner", enabled=not a.json or sys.stderr.isatty()) as prog:

        def on_step(i: int, n: int, k: int = 0) -> None:  # one step of the display per second of sim time
            reached = k * limit_s + min(limit_s, int(i * cfg.ts + 1e-9))
            if reached > prog.done:
                prog.advance(reached - prog.done, note=f"{cfg.mode if k == 0 else 'baseline'} t = {i * cfg.ts:.0f} s")

        res = run_closed_loop(sc, cfg, planner, record=a.plot is not None, on_step=on_step)
        prog.advance(limit_s - prog.done, note=f"{cfg.mode}: {'reached' if res['reached'] else 'not reached'}")
        if a.plot is not None:
            bcfg = replace(cfg, mode="baseline")
            base = run_closed_loop(
                sc, bcfg, SharedAutonomyPlanner(bcfg), record=True, on_step=lambda i, n: on_step(i, n, 1)
            )
            prog.advance(prog.total - prog.done, note="baseline done")
    if a.plot is not None:
        res["obstacles"], res["goal"] = sc.obstacles_array().tolist(), list(sc.goal.pose)
        res["plots"] = _plot(res, base, a.plot, sc.name)
        res["baseline_min_obstacle_distance_m"] = base["min_obstacle_distance_m"]
        res.pop("trace")
        res.pop("obstacles")
        res.pop("goal")
    if a.json:
        print(json.dumps(res))
    else:
        print(f"{sc.name}, mode {cfg.mode}, solver {cfg.solver}: closed loop of the planner on the unicycle (3)")
        print(quantity_table({k: v for k, v in res.items() if k != "plots"}, UNITS))
        for line in failure_sentences(res, FAILURES):
            print(line)
        if res.get("plots"):
            print("figures: " + ", ".join(res["plots"]))
    return 0 if res["reached"] and res["contacts"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
