"""``tandem experiment adaptation``: does the PGD law (19) learn the operator's theta?

A simulated Boltzmann operator (4) of known theta drives lab_gA in shared mode (the planner's
closed loop of ``tandem eval planner``); episodes repeat from the start (jittered by a seeded
0.3 m / 0.3 rad) while theta-hat carries over, for ``--duration`` seconds of stack time. For
each adaptation gain Gamma (the paper's 0.01 I and larger) and each initial theta-hat (the
paper's (0.4, 5, 2, 2) and wrong values) it records theta-hat and the error between the
predicted human action u^H_{t|t} (the NMPC's, from the stationarity condition (6)) and the
measured one.

Reported per run: the final theta-hat and its distance to the true theta (relative, per
component), the RMS prediction error over the first and the last 20 % of the run, and an
oscillation index per component (total variation / net change: 1 = monotone). And once for
the trajectories: identifiability, the singular values of the information matrix
sum_t J_t^T Gamma J_t with J_t = du^H/dtheta (17) at the true theta along the visited states:
a direction with a singular value near zero cannot be learned from these trajectories,
whatever the gain. Figures: theta-hat over time per gain (true theta dashed), the prediction
error per gain, theta-hat from every initial value at the largest gain that converged without
oscillation.

    tandem experiment adaptation [--duration 120] [--gammas 0.01,0.1,1,10] [--out DIR] [--jobs N] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from bench.pool import pool_map
from deploy.progress import Progress

__all__ = ["main", "run_one", "information_matrix", "oscillation_index"]

TRUE_THETA = (4.0, 1.0, 0.5, 0.05)  # the simulated operator's (theta1_xy, theta1_yaw, theta2, theta3)
INITIALS = {
    "paper": (0.4, 5.0, 2.0, 2.0),  # Sec. V-A's theta-hat(0)
    # wrong in direction, not only in scale (the stationarity condition (6) cannot see the scale):
    "wrong_a": (12.0, 0.3, 5.0, 1.0),  # 20 deg from the operator's theta
    "wrong_b": (1.0, 3.0, 0.1, 0.01),  # 58 deg from it
}
LABELS = ("theta1_xy", "theta1_yaw", "theta2", "theta3")
_SERIES = ("t", "theta", "err_norm", "states", "u_h", "direction_error_deg")  # per-tick series, not in the table


def oscillation_index(series: np.ndarray) -> float:
    """Total variation / |net change| of a 1-D series (1: monotone; large: oscillating; inf: no net change)."""
    tv = float(np.sum(np.abs(np.diff(series))))
    net = abs(float(series[-1] - series[0]))
    if tv == 0.0:
        return 1.0
    return tv / net if net > 0 else math.inf


def information_matrix(states: np.ndarray, u_meas: np.ndarray, goal: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """sum_t J_t^T J_t, J_t = du^H/dtheta (17) at the true theta, over the visited (x, u^H) pairs."""
    from services.planner.core.adaptation import pgd_gradient
    from services.planner.core.models import predicted_human_action

    th = np.array(TRUE_THETA)
    F = np.zeros((4, 4))
    for x, u in zip(states, u_meas, strict=True):
        u_true = predicted_human_action(x, th, goal, obstacles[:, :2], 0.1, u0=u)
        if not np.all(np.isfinite(u_true)):
            continue
        _, j = pgd_gradient(x, u_true, u_true, th, goal, obstacles[:, :2], 0.1, (1.0, 1.0))
        if np.all(np.isfinite(j)):
            F += j.T @ j
    return F


def run_one(job: tuple[float, str, float, int]) -> dict[str, Any]:
    """One closed loop of ``duration`` s at gain ``gamma`` from the initial value ``init``."""
    gamma, init, duration, seed = job
    from bench.eval_planner import config_from_scenario
    from services.common.scenario import load_scenario
    from services.planner.core.models import BoltzmannOperator, unicycle_step
    from services.planner.core.planner import SharedAutonomyPlanner
    from services.planner.core.walls import room_walls, with_walls

    sc = load_scenario("lab_gA")
    cfg = replace(config_from_scenario(sc), adapt_gain=(gamma, gamma), theta0=INITIALS[init])
    planner = SharedAutonomyPlanner(cfg)
    op = BoltzmannOperator(TRUE_THETA, beta=1e3, seed=seed, ts=cfg.ts, d_th=cfg.d_th)
    goal, obs = np.array(sc.goal.pose, float), sc.obstacles_array()
    walls = room_walls(*sc.world.size[:2]) if sc.world.walls else None
    rng = np.random.default_rng(seed)
    start = np.array(sc.robot.start, float)
    x = start.copy()
    t_ep, episodes = 0.0, 1
    rec: dict[str, list[Any]] = {"t": [], "theta": [], "err": [], "x": [], "u_h": [], "adapting": []}
    n = int(round(duration / cfg.ts))
    for k in range(n):
        u_h = np.array(op.act(x, goal, obs))
        st = planner.step(x, goal, with_walls(obs, x, walls, cfg), u_h)
        rec["t"].append(k * cfg.ts)
        rec["theta"].append(st.theta_hat.copy())
        rec["err"].append(st.u_h_pred - u_h)
        rec["x"].append(x.copy())
        rec["u_h"].append(u_h)
        rec["adapting"].append(st.adapting)
        x = unicycle_step(x, st.u, cfg.ts)
        t_ep += cfg.ts
        if np.hypot(*(x[:2] - goal[:2])) <= sc.goal.tolerance or t_ep >= 40.0:  # next episode, theta-hat kept
            x = start + np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)])
            th = planner.theta.copy()
            planner.reset(theta0=th)
            t_ep, episodes = 0.0, episodes + 1
    theta = np.array(rec["theta"])
    err = np.array(rec["err"])
    m = max(1, len(err) // 5)
    true = np.array(TRUE_THETA)
    angle = [_angle_deg(th, true) for th in theta]
    return {
        "gamma": gamma,
        "init": init,
        "episodes": episodes,
        "adapting_fraction": float(np.mean(rec["adapting"])),
        "theta_final": theta[-1].tolist(),
        "relative_error_final": (np.abs(theta[-1] - true) / true).tolist(),
        "relative_error_initial": (np.abs(np.array(INITIALS[init]) - true) / true).tolist(),
        "rms_err_first": float(np.sqrt(np.mean(np.sum(err[:m] ** 2, axis=1)))),
        "rms_err_last": float(np.sqrt(np.mean(np.sum(err[-m:] ** 2, axis=1)))),
        "oscillation": [oscillation_index(theta[:, i]) for i in range(4)],
        "direction_error_deg_initial": _angle_deg(np.array(INITIALS[init]), true),
        "direction_error_deg_final": angle[-1],
        "direction_error_deg": angle,
        "t": rec["t"],
        "theta": theta.tolist(),
        "err_norm": np.linalg.norm(err, axis=1).tolist(),
        "states": np.array(rec["x"]).tolist(),
        "u_h": np.array(rec["u_h"]).tolist(),
    }


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two parameter vectors [deg]: the part of theta the stationarity condition (6) sees."""
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _converged(r: dict[str, Any]) -> bool:
    """Prediction error down and no component oscillating (index < 3) while moving."""
    return r["rms_err_last"] < r["rms_err_first"] and all(o < 3.0 for o in r["oscillation"])


def _figures(rows: list[dict[str, Any]], out: Path, best_gamma: float | None) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    paper = [r for r in rows if r["init"] == "paper"]
    fig, axs = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for i, ax in enumerate(axs.ravel()):
        for r in paper:
            ax.plot(r["t"], np.array(r["theta"])[:, i], label=f"Gamma = {r['gamma']:g}")
        ax.axhline(TRUE_THETA[i], ls="--", color="k", label="operator's true value")
        ax.set_title(LABELS[i])
        ax.set_yscale("log")
        ax.set_ylabel("weight theta-hat [-], log scale", fontsize=8)
    axs[0, 0].legend(fontsize=7)
    for ax in axs[1]:
        ax.set_xlabel("stack time t [s]")
    fig.suptitle("theta-hat from the paper's theta-hat(0) = (0.4, 5, 2, 2), per adaptation gain Gamma (19)")
    files.append(str(out / "adaptation_theta_by_gamma.png"))
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    fig, (ax, bx) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for r in paper:
        e = np.array(r["err_norm"])
        w = min(50, len(e))
        ax.plot(r["t"][w - 1 :], np.convolve(e, np.ones(w) / w, mode="valid"), label=f"Gamma = {r['gamma']:g}")
        bx.plot(r["t"], r["direction_error_deg"], label=f"Gamma = {r['gamma']:g}")
    ax.set_ylabel("|u^H predicted - measured|\n5 s mean [m/s, rad/s]")
    ax.set_title("Prediction error of the human model (6) while theta-hat adapts")
    ax.legend(fontsize=8)
    bx.set_ylabel("angle(theta-hat, theta) [deg]")
    bx.set_xlabel("stack time t [s]")
    bx.set_title("Direction error: (6) fixes theta only up to scale")
    files.append(str(out / "adaptation_prediction_error.png"))
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    if best_gamma is not None:
        fig, axs = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
        for i, ax in enumerate(axs.ravel()):
            for r in (r for r in rows if r["gamma"] == best_gamma):
                ax.plot(r["t"], np.array(r["theta"])[:, i], label=f"from {r['init']}")
            ax.axhline(TRUE_THETA[i], ls="--", color="k", label="operator's true value")
            ax.set_title(LABELS[i])
            ax.set_yscale("log")
            ax.set_ylabel("weight theta-hat [-], log scale", fontsize=8)
        axs[0, 0].legend(fontsize=7)
        for ax in axs[1]:
            ax.set_xlabel("stack time t [s]")
        fig.suptitle(f"theta-hat from different initial values, Gamma = {best_gamma:g}")
        files.append(str(out / "adaptation_theta_by_initial.png"))
        fig.savefig(files[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
    return files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem experiment adaptation", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0, help="[s] of stack time per run (default 120)")
    ap.add_argument("--gammas", default="0.01,0.1,1,10", help="adaptation gains Gamma (diag, both entries)")
    ap.add_argument("--initials", default=",".join(INITIALS), help=f"initial theta-hat: {', '.join(INITIALS)}")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="directory for figures and results (default runs/)")
    ap.add_argument("--json", action="store_true", help="print the results as one JSON object")
    a = ap.parse_args(argv)
    try:
        gammas = [float(g) for g in a.gammas.split(",")]
    except ValueError:
        ap.error(f"--gammas: {a.gammas!r} is not a comma-separated list of numbers")
    if not all(g > 0 and math.isfinite(g) for g in gammas):
        ap.error(f"--gammas: every gain must be a positive number, got {a.gammas!r}")
    inits = a.initials.split(",")
    bad = [i for i in inits if i not in INITIALS]
    if bad:
        ap.error(f"--initials: {bad[0]!r} is not one of {', '.join(INITIALS)}")
    if not a.duration > 0:
        ap.error(f"--duration: must be positive, got {a.duration}")
    out = a.out or Path("runs") / time.strftime("adaptation-%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(g, i, a.duration, a.seed) for g in gammas for i in inits]
    rows: list[dict[str, Any]] = []
    with Progress(total=len(jobs), label="experiment adaptation") as prog:
        for r in pool_map(run_one, jobs, a.jobs, label="adaptation"):
            rows.append(r)
            prog.advance(
                note=f"Gamma {r['gamma']:g} from {r['init']}: theta-hat "
                f"({', '.join(f'{v:.3g}' for v in r['theta_final'])}), prediction error RMS "
                f"{r['rms_err_first']:.3f} -> {r['rms_err_last']:.3f}"
            )
    ref = next((r for r in rows if r["init"] == "paper"), rows[0])
    lab = _lab()
    info = information_matrix(
        np.array(ref["states"]), np.array(ref["u_h"]), np.array(lab.goal.pose, float), lab.obstacles_array()
    )
    sv = np.linalg.svd(info, compute_uv=False)
    _, vecs = np.linalg.eigh(info)
    weakest = vecs[:, 0]
    ok = [r["gamma"] for r in rows if r["init"] == "paper" and _converged(r)]
    best = max(ok) if ok else None
    figs = _figures(rows, out, best)
    summary = {
        "true_theta": list(TRUE_THETA),
        "information_singular_values": sv.tolist(),
        "information_condition": float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf,
        "weakest_direction": weakest.tolist(),
        "largest_gamma_converging_without_oscillation": best,
        "runs": [{k: v for k, v in r.items() if k not in _SERIES} for r in rows],
        "figures": figs,
    }
    (out / "results.json").write_text(json.dumps(summary, indent=2))
    if a.json:
        print(json.dumps(summary))
    else:
        print(
            "| Gamma [-] | from | episodes | adapting [% of steps] | theta-hat final [-] | direction error initial "
            "-> final [deg] | rel. error initial -> final (per component) [-] | pred. error RMS first -> last 20 % "
            "[m/s, rad/s] | oscillation index [-] |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for r in summary["runs"]:
            print(
                f"| {r['gamma']:g} | {r['init']} | {r['episodes']} | {100 * r['adapting_fraction']:.0f} | "
                f"({', '.join(f'{v:.3g}' for v in r['theta_final'])}) | "
                f"{r['direction_error_deg_initial']:.1f} -> {r['direction_error_deg_final']:.1f} | "
                + ", ".join(
                    f"{a:.2f} -> {b:.2f}"
                    for a, b in zip(r["relative_error_initial"], r["relative_error_final"], strict=True)
                )
                + f" | {r['rms_err_first']:.3f} -> {r['rms_err_last']:.3f} | "
                + ", ".join("inf" if not math.isfinite(o) else f"{o:.1f}" for o in r["oscillation"])
                + " |"
            )
        print(
            f"information matrix singular values {', '.join(f'{v:.3g}' for v in sv)} "
            f"(condition {summary['information_condition']:.3g}); weakest direction "
            f"({', '.join(f'{v:+.2f}' for v in weakest)}) in ({', '.join(LABELS)})"
        )
        print(f"largest Gamma converging without oscillation (from the paper's theta-hat(0)): {best}")
        bad = [r for r in rows if not _converged(r)]
        if bad:
            print(
                f"{len(bad)} of {len(rows)} runs did not converge without oscillation (prediction error not lower in "
                f"the last 20 % than in the first, or an oscillation index >= 3): "
                + ", ".join(f"Gamma {r['gamma']:g} from {r['init']}" for r in bad)
            )
        print(f"figures: {', '.join(figs)}; results: {out / 'results.json'}")
    return 0


def _lab() -> Any:
    from services.common.scenario import load_scenario

    return load_scenario("lab_gA")


if __name__ == "__main__":
    sys.exit(main())
