"""`tandem experiment planner`: random cluttered labs, shared vs baseline, and the ablation.

Each run is the kinematic closed loop of `tandem eval planner` on a `random_lab(seed)`
scenario with a simulated Boltzmann operator of varied goal-directed theta and noise
(beta). Reports success (goal within 0.25 m before the time limit), contacts (steps with the
Go2's 0.70 x 0.31 m footprint overlapping a cylinder or a wall), the minimum footprint
clearance and centre-distance distributions, time to goal and solve times,
for: baseline (lambda = 0), shared (lambda = 0.35, w = 1e3), and the paper's ablation
lambda in {0.1, 0.35, 0.5} (w = 1e3) and w in {10, 1e3, 1e4} (lambda = 0.35); and beside
shared, the same with the planner's ``paper`` profile (the paper's formulation and IPOPT alone,
docs/planner.md, Profiles). Default 20 scenarios (--n 100 for the full set); --jobs parallel
processes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from bench.pool import pool_map
from bench.report import failure_sentences
from deploy.progress import Progress

__all__ = ["main", "CONFIGS", "scenario_for", "feasible"]


def feasible(seed: int) -> bool:
    """A grid planner finds a path from start to goal whose centre line keeps the footprint's half-width
    (0.155 m) from every cylinder and wall (services/common/gridpath.py)."""
    from services.common.gridpath import grid_path
    from services.go2_model.footprint import FOOTPRINT

    sc = scenario_for(seed, 60.0)
    path = grid_path(
        sc.robot.start, sc.goal.pose, sc.obstacles_array(), sc.world.size, FOOTPRINT.width / 2, walls=sc.world.walls
    )
    return path is not None


CONFIGS = [  # name, mode, lambda, w, planner profile
    ("baseline", "baseline", 0.35, 1e3, "tandem"),
    ("shared", "shared", 0.35, 1e3, "tandem"),
    ("shared-paper", "shared", 0.35, 1e3, "paper"),
    ("lambda=0.1", "shared", 0.1, 1e3, "tandem"),
    ("lambda=0.5", "shared", 0.5, 1e3, "tandem"),
    ("w=10", "shared", 0.35, 10.0, "tandem"),
    ("w=1e4", "shared", 0.35, 1e4, "tandem"),
]


def scenario_for(seed: int, time_limit: float):
    """Random lab ``seed`` with its operator: even seeds a human-like operator drawn from the study's
    population (bench/experiment_study.py), odd seeds a Boltzmann operator of varied theta and beta."""
    from services.common.scenario import OperatorCfg, random_lab

    rng = np.random.default_rng(10_000 + seed)
    if seed % 2 == 0:
        from bench.experiment_study import _human_operator, operator_cfg

        op = operator_cfg({**_human_operator(rng), "seed": seed})
        return random_lab(seed, operator=op, time_limit=time_limit)
    theta = (
        float(rng.uniform(2.0, 6.0)),
        float(rng.uniform(0.5, 2.0)),
        float(rng.uniform(0.3, 1.0)),
        float(rng.uniform(0.02, 0.2)),
    )
    beta = float(rng.choice([30.0, 100.0, 300.0]))
    return random_lab(seed, operator=OperatorCfg(theta=theta, beta=beta, seed=seed), time_limit=time_limit)


_PLANNERS: dict = {}


def _run(job):
    seed, name, mode, lam, w, profile, time_limit = job
    from bench.eval_planner import config_from_scenario, run_closed_loop
    from services.planner.core.planner import SharedAutonomyPlanner

    sc = scenario_for(seed, time_limit)
    cfg = config_from_scenario(sc, mode=mode, lambda_=lam, w=w, profile=profile)
    pl = _PLANNERS.get(cfg)
    if pl is None:
        pl = _PLANNERS[cfg] = SharedAutonomyPlanner(cfg)
    out = run_closed_loop(sc, cfg, pl)
    return {
        "seed": seed,
        "config": name,
        "reached": out["reached"],
        "time_to_goal_s": out["time_to_goal_s"],
        "min_d": out["min_obstacle_distance_m"],
        "min_clearance": out["min_clearance_m"] if out["min_clearance_m"] is not None else float("inf"),
        "contacts": out["contacts"],
        "failed_solves": out["failed_solves"],
        "solve_median_ms": out["solve_ms"]["median"],
        "solve_p99_ms": out["solve_ms"]["p99"],
        "guarded": out["guarded_steps"],
        "max_slack": out["max_slack"],
    }


def summarise(rows: list[dict]) -> list[dict]:
    out = []
    for name, *_ in CONFIGS:
        r = [x for x in rows if x["config"] == name]
        if not r:
            continue
        md = np.array([x["min_d"] for x in r])
        mc = np.array([x["min_clearance"] for x in r])
        tg = [x["time_to_goal_s"] for x in r if x["reached"]]
        out.append(
            {
                "config": name,
                "runs": len(r),
                "reached": int(sum(bool(x["reached"]) for x in r)),
                "success_rate": float(np.mean([x["reached"] for x in r])),
                "runs_with_contact": int(sum(x["contacts"] > 0 for x in r)),
                "contact_steps": int(sum(x["contacts"] for x in r)),
                "min_clearance_min": float(mc.min()),
                "min_clearance_median": float(np.median(mc)),
                "min_d_p5": float(np.percentile(md, 5)),
                "min_d_median": float(np.median(md)),
                "min_d_min": float(md.min()),
                "time_to_goal_median_s": float(np.median(tg)) if tg else None,
                "failed_solves": int(sum(x["failed_solves"] for x in r)),
                "guarded_steps": int(sum(x["guarded"] for x in r)),
                "solve_median_ms": float(np.median([x["solve_median_ms"] for x in r])),
            }
        )
    return out


def table(summary: list[dict]) -> str:
    head = (
        "| config | runs | success | runs w/ contact (steps) | min footprint clearance median / min [m] | "
        "min centre dist p5 / median / min [m] | time to goal median [s] | failed solves | guard steps | "
        "solve median [ms] |"
    )
    lines = [head, "|" + "---|" * 10]
    for s in summary:
        tg = "-" if s["time_to_goal_median_s"] is None else f"{s['time_to_goal_median_s']:.1f}"
        lines.append(
            f"| {s['config']} | {s['runs']} | {s['reached']} ({100 * s['success_rate']:.0f}%) | "
            f"{s['runs_with_contact']} ({s['contact_steps']}) | "
            f"{s['min_clearance_median']:.3f} / {s['min_clearance_min']:.3f} | "
            f"{s['min_d_p5']:.3f} / {s['min_d_median']:.3f} / {s['min_d_min']:.3f} | {tg} | "
            f"{s['failed_solves']} | {s['guarded_steps']} | {s['solve_median_ms']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tandem experiment planner", description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20, help="random lab scenarios (the full study: 100)")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--time-limit", type=float, default=60.0, help="[s] of simulated time per run")
    ap.add_argument("--configs", default=",".join(c[0] for c in CONFIGS), help="comma-separated subset")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--runs-out", default="", help="append every finished run as one JSON line to this file")
    a = ap.parse_args(argv)
    wanted = set(a.configs.split(","))
    names = [c[0] for c in CONFIGS]
    unknown = sorted(wanted - set(names))
    if unknown:
        print(
            f"tandem experiment planner: unknown config {', '.join(unknown)} (valid: {', '.join(names)})",
            file=sys.stderr,
        )
        return 2
    if a.n < 1 or a.jobs < 1 or not a.time_limit > 0:
        print("tandem experiment planner: --n and --jobs must be >= 1 and --time-limit > 0 s", file=sys.stderr)
        return 2
    seeds = list(range(a.first_seed, a.first_seed + a.n))
    infeasible = [s for s in seeds if not feasible(s)]
    if infeasible:
        print(
            f"infeasible (no path keeping the footprint's half-width), skipped: seeds {infeasible}",
            file=sys.stderr,
            flush=True,
        )
    seeds = [s for s in seeds if s not in infeasible]
    jobs = [(s, *c, a.time_limit) for c in CONFIGS if c[0] in wanted for s in seeds]
    t0 = time.time()
    rows = []
    try:
        with Progress(total=len(jobs), label="planner") as bar:
            for r in pool_map(_run, jobs, a.jobs, label="planner"):
                rows.append(r)
                if a.runs_out:
                    with open(a.runs_out, "a") as fh:
                        fh.write(json.dumps(r) + "\n")
                bar.advance(note=f"seed {r['seed']} {r['config']}: reached={r['reached']} contacts={r['contacts']}")
    except KeyboardInterrupt:
        kept = f"; they are in {a.runs_out}" if a.runs_out else ""
        print(f"[planner] interrupted after {len(rows)} of {len(jobs)} runs{kept}", file=sys.stderr)
        return 130
    summary = summarise(rows)
    if a.json:
        print(json.dumps({"n_scenarios": a.n, "infeasible": infeasible, "summary": summary, "runs": rows}))
    else:
        print(
            f"{a.n} random labs (seeds {a.first_seed}..{a.first_seed + a.n - 1}): {len(seeds)} feasible, "
            f"infeasible and skipped: {infeasible or 'none'}; {time.time() - t0:.0f} s"
        )
        print(table(summary))
        for line in failure_lines(summary):
            print(line)
        failed = [f"{r['seed']} ({r['config']})" for r in rows if r["config"].startswith("shared") and not r["reached"]]
        print(f"shared runs that did not reach the goal: {', '.join(failed) or 'none'}")
    return 0


def failure_lines(summary: list[dict]) -> list[str]:
    """A sentence on every non-zero failure count of every configuration."""
    out = []
    for s in summary:
        failed_runs = s["runs"] - round(s["success_rate"] * s["runs"])
        sentences = failure_sentences(
            {**s, "not_reached": failed_runs},
            {
                "not_reached": "{n} of " + str(s["runs"]) + " runs did not reach the goal before the time limit.",
                "runs_with_contact": "{n} runs had the Go2's footprint touching a cylinder or a wall ("
                + str(s["contact_steps"])
                + " steps of 0.1 s in all).",
                "failed_solves": "{n} solves failed (the planner applied its shifted last good plan, or stopped).",
            },
        )
        out += [f"{s['config']}: {x}" for x in sentences]
    return out


if __name__ == "__main__":
    sys.exit(main())
