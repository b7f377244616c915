"""``tandem experiment study``: the paper's user study (Sec. V-B), simulated or with people.

Simulated (default): ``--operators`` simulated operators of varied theta and noise (beta),
each doing 4 trials (targets gA and gB, shared and baseline, order randomised per
operator), every trial a real ``tandem up`` of the stack. Prints success rate, collisions
and the minimum-distance distribution, shared vs baseline, writes ``results.json``, a
Markdown table, and the figures (Fig. 3 and Fig. 5 of a representative operator, Fig. 4
shared vs baseline) under ``--out``.

Protocol (``--protocol --participant ID``): for real participants with a joystick: the
trial order is randomised and blinded (the mode is never shown), after each target pair
the paper's Table I questions are asked on a 7-point Likert scale and recorded per trial.
``--analyze DIR`` runs the paired t-test the paper reports on the recorded answers.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np

__all__ = ["main", "simulated_operators", "trial_order", "QUESTIONS", "paired_t"]

QUESTIONS = (
    "Q1: I could command the robot to do what I intended with ease.",
    "Q2: I could feel the assistive movements from the robot.",
    "Q3: Autonomy assisted me in completing the task.",
)
TRIALS = (("lab_gA", "shared"), ("lab_gA", "baseline"), ("lab_gB", "shared"), ("lab_gB", "baseline"))


N_BOLTZMANN = 2  # of every 12 operators: the paper's model (4), whose true theta Fig. 5 can show


def _boltzmann_operator(rng: np.random.Generator) -> dict:
    theta = np.array([4.0, 1.0, 0.5, 0.05]) * np.exp(rng.normal(0.0, 0.35, 4))
    beta = float(np.exp(rng.uniform(math.log(30.0), math.log(300.0))))
    return {"model": "boltzmann", "theta": [round(float(t), 4) for t in theta], "beta": round(beta, 2)}


def _human_operator(rng: np.random.Generator) -> dict:
    """A person drawn from the population docs/study.md calibrates (services/teleop/core/human.py)."""
    return {
        "model": "human",
        "reaction_delay": round(float(rng.uniform(0.2, 0.4)), 3),
        "preferred_speed": round(float(rng.uniform(0.25, 0.4)), 3),
        "stick_noise": round(float(rng.uniform(0.02, 0.08)), 3),
        "stick_steps": int(rng.choice([16, 32, 128])),
        "inattention_rate": round(float(rng.uniform(0.02, 0.1)), 3),
        "inattention_s": round(float(rng.uniform(0.5, 1.5)), 3),
        "deadman_rate": round(float(rng.uniform(0.0, 0.05)), 3),
        "deadman_s": round(float(rng.uniform(0.5, 2.0)), 3),
        "route_clearance": round(float(rng.uniform(0.08, 0.3)), 3),
        "lookahead": round(float(rng.uniform(0.6, 1.5)), 3),
        "turn_gain": round(float(rng.uniform(1.0, 2.5)), 3),
    }


def simulated_operators(n: int, seed: int = 0) -> list[dict]:
    """n operators: of every 12, N_BOLTZMANN of the paper's Boltzmann model (theta log-normally around
    the goal-directed (4, 1, 0.5, 0.05), beta in [30, 300]) and the rest human-like operators."""
    rng = np.random.default_rng(seed)
    ops = []
    for i in range(n):
        op = _boltzmann_operator(rng) if i % 12 >= 12 - N_BOLTZMANN else _human_operator(rng)
        ops.append({"id": f"S{i + 1:02d}", **op, "seed": int(1000 + i)})
    return ops


def operator_cfg(op: dict):
    """The scenario's OperatorCfg of a study operator (a dict of simulated_operators)."""
    from services.common.scenario import HUMAN_KEYS, OperatorCfg

    if op["model"] == "boltzmann":
        return OperatorCfg(model="boltzmann", theta=tuple(op["theta"]), beta=op["beta"], seed=op["seed"])
    return OperatorCfg(model=op["model"], seed=op["seed"], **{k: op[k] for k in HUMAN_KEYS if k in op})


def trial_order(participant: str, seed: int = 0) -> list[tuple[str, str]]:
    """Randomised order of the 4 trials for one participant (reproducible from its id)."""
    rng = random.Random(f"{seed}:{participant}")
    order = list(TRIALS)
    rng.shuffle(order)
    return order


def paired_t(a: list[float], b: list[float]) -> dict:
    """Paired t-test of a vs b (scipy.stats.ttest_rel)."""
    from scipy import stats

    if len(a) != len(b) or len(a) < 2:
        return {"n": len(a), "t": None, "p": None}
    r = stats.ttest_rel(a, b)
    return {
        "n": len(a),
        "t": float(r.statistic),
        "p": float(r.pvalue),
        "mean_a": float(np.mean(a)),
        "mean_b": float(np.mean(b)),
    }


def run_trial(
    scenario_name: str,
    mode: str,
    op: dict,
    kinematic: bool,
    run_dir: Path,
    duration: float | None,
    port: int,
    planner_profile: str = "tandem",
) -> dict:
    """One real `tandem up` of the stack with this operator and mode; returns its summary."""
    from deploy.launcher import Launcher, LaunchOptions
    from deploy.stack import load_stack
    from services.common.scenario import load_scenario, scenario_to_toml

    sc = load_scenario(scenario_name)
    sc = replace(
        sc,
        operator=operator_cfg(op),
        planner=replace(
            sc.planner,
            mode=cast(Literal["shared", "baseline", "autonomy"], mode),
            profile=cast(Literal["tandem", "paper"], planner_profile),
        ),
        name=f"{sc.name}-{op['id']}-{mode}",
    )
    run_dir.mkdir(parents=True, exist_ok=True)
    sc_path = run_dir / "trial_scenario.toml"
    sc_path.write_text(scenario_to_toml(sc))
    dur = duration or sc.run.time_limit
    opts = LaunchOptions(
        profile="sim",
        duration_s=dur,
        kinematic=kinematic,
        listen=f"tcp/127.0.0.1:{port}",
        run_dir=run_dir,
        quiet=True,
        goal=tuple(sc.goal.pose),
        placeholders={
            "scenario": str(sc_path),
            "mode": mode,
            "planner_profile": planner_profile,
            "operator": "sim",
            "duration": repr(dur),
            "viewer": "",
            "kinematic": "--kinematic" if kinematic else "",
        },
    )
    code = Launcher(load_stack("sim"), opts).run()
    summ = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").exists() else {}
    summ["exit_code"] = code
    return summ


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


SUMMARY_KEYS = (
    "reached",
    "time_to_goal_s",
    "min_obstacle_distance_m",
    "collisions",
    "contacts",
    "min_clearance_m",
    "min_wall_clearance_m",
    "fell",
    "wall_collisions",
    "min_wall_distance_m",
    "close_calls",
    "exit_code",
    "theta_hat_final",
    "planner_solve_ms",
)


def _trial_job(job: tuple) -> dict:
    """One trial in a worker process: run it and return its row (the stack's summary keys)."""
    op, scn, mode, kinematic, rd, duration, profile = job
    t0 = time.monotonic()
    s = run_trial(scn, mode, op, kinematic, Path(rd), duration, _free_port(), profile)
    return {
        "operator": op["id"],
        "model": op["model"],
        "scenario": scn,
        "mode": mode,
        "run_dir": str(rd),
        "wall_s": round(time.monotonic() - t0, 1),
        **{k: s.get(k) for k in SUMMARY_KEYS},
    }


def aggregate(rows: list[dict]) -> dict[str, dict[str, Any]]:
    """Per mode: success, footprint contacts, clearances, distances, times."""
    agg: dict[str, dict[str, Any]] = {}
    for mode in ("shared", "baseline"):
        r = [x for x in rows if x["mode"] == mode]
        d = [x["min_obstacle_distance_m"] for x in r if x["min_obstacle_distance_m"] is not None]
        c = [x["min_clearance_m"] for x in r if x.get("min_clearance_m") is not None]
        agg[mode] = {
            "trials": len(r),
            "reached": int(sum(bool(x["reached"]) for x in r)),
            "success_rate": float(np.mean([bool(x["reached"]) for x in r])) if r else None,
            "collisions": int(sum(x["collisions"] or 0 for x in r)),
            "contacts": int(sum(x.get("contacts") or 0 for x in r)),
            "trials_with_contact": int(sum(bool(x.get("contacts")) for x in r)),
            "min_clearance_m": min(c, default=None),
            "median_min_clearance_m": float(np.median(c)) if c else None,
            "falls": int(sum(bool(x["fell"]) for x in r)),
            "wall_collisions": int(sum(x.get("wall_collisions") or 0 for x in r)),
            "min_wall_distance_m": min(
                (x["min_wall_distance_m"] for x in r if x.get("min_wall_distance_m") is not None), default=None
            ),
            "min_distance_m": {"min": float(np.min(d)), "median": float(np.median(d)), "max": float(np.max(d))}
            if d
            else None,
            "time_to_goal_s_median": float(np.median([x["time_to_goal_s"] for x in r if x["time_to_goal_s"]]))
            if any(x["time_to_goal_s"] for x in r)
            else None,
        }
    return agg


def _f(v: Any, fmt: str = ".2f") -> str:
    return "-" if v is None else format(v, fmt)


def tables(res: dict) -> str:
    """The study's Markdown: the aggregate per mode, then per operator (baseline and shared)."""
    md = [
        "| mode | trials | reached | footprint contact ticks (trials) | min footprint clearance min / median [m] "
        "| min centre distance min / median / max [m] | median time to goal [s] | falls |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for mode, g in res["aggregate"].items():
        m = g["min_distance_m"]
        md.append(
            f"| {mode} | {g['trials']} | {g['reached']}/{g['trials']} | {g['contacts']} ({g['trials_with_contact']}) "
            f"| {_f(g['min_clearance_m'], '.3f')} / {_f(g['median_min_clearance_m'], '.3f')} | "
            + (f"{m['min']:.2f} / {m['median']:.2f} / {m['max']:.2f}" if m else "-")
            + f" | {_f(g['time_to_goal_s_median'], '.1f')} | {g['falls']} |"
        )
    md += [
        "",
        "| operator | model | mode | reached / trials | contact ticks | min footprint clearance [m] "
        "| min centre distance [m] | time to goal gA / gB [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for op in res["operators"]:
        for mode in ("baseline", "shared"):
            r = [x for x in res["trials"] if x["operator"] == op["id"] and x["mode"] == mode]
            if not r:
                continue
            by = {x["scenario"]: x for x in r}
            cl = [x["min_clearance_m"] for x in r if x.get("min_clearance_m") is not None]
            dm = [x["min_obstacle_distance_m"] for x in r if x.get("min_obstacle_distance_m") is not None]
            tg = " / ".join(_f(by[s_]["time_to_goal_s"], ".1f") if s_ in by else "-" for s_ in ("lab_gA", "lab_gB"))
            md.append(
                f"| {op['id']} | {op['model']} | {mode} | {sum(bool(x['reached']) for x in r)}/{len(r)} "
                f"| {sum(x.get('contacts') or 0 for x in r)} | {_f(min(cl, default=None), '.3f')} "
                f"| {_f(min(dm, default=None))} | {tg} |"
            )
    return "\n".join(md) + "\n"


def collect_results(a: argparse.Namespace) -> int:
    """Rebuild results.json/.md from the trial directories a (possibly unfinished) study left in --out."""
    out = Path(a.out)
    ops = simulated_operators(a.operators, a.seed)
    rows = []
    for op in ops:
        for scn, mode in trial_order(op["id"], a.seed):
            rd = out / f"{op['id']}-{scn}-{mode}"
            p = rd / "summary.json"
            if p.exists():
                s = json.loads(p.read_text())
                rows.append(
                    {
                        "operator": op["id"],
                        "model": op["model"],
                        "scenario": scn,
                        "mode": mode,
                        "run_dir": str(rd),
                        **{k: s.get(k) for k in SUMMARY_KEYS},
                    }
                )
    res: dict[str, Any] = {
        "profile": "kinematic" if a.kinematic else "legged",
        "planner_profile": a.planner_profile,
        "operators": ops,
        "trials": rows,
        "aggregate": aggregate(rows),
    }
    (out / "results.json").write_text(json.dumps(res, indent=2))
    md = tables(res)
    (out / "results.md").write_text(md)
    print(md)
    return 0


def simulated(a: argparse.Namespace) -> int:
    from bench.pool import pool_map
    from deploy.progress import Progress

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    ops = simulated_operators(a.operators, a.seed)
    jobs = [
        (op, scn, mode, a.kinematic, str(out / f"{op['id']}-{scn}-{mode}"), a.duration, a.planner_profile)
        for op in ops
        for scn, mode in trial_order(op["id"], a.seed)
        if (a.modes is None or mode in a.modes) and (a.only is None or op["id"] in a.only)
    ][: a.limit or None]
    rows: list[dict] = []
    n_jobs = max(1, a.jobs or os.cpu_count() or 1)
    print(
        f"[study] {len(jobs)} trials ({'kinematic' if a.kinematic else 'legged'}), {n_jobs} in parallel",
        file=sys.stderr,
    )
    try:
        with Progress(total=len(jobs), label="study") as bar:
            for r in pool_map(_trial_job, jobs, n_jobs, ordered=False, label="study"):
                rows.append(r)
                bar.advance(
                    note=f"{r['operator']} {r['scenario']} {r['mode']}: reached={r['reached']} "
                    f"contacts={r['contacts']} clearance={_f(r['min_clearance_m'], '.3f')} ({r['wall_s']:.0f} s)"
                )
    except KeyboardInterrupt:
        print(
            f"[study] interrupted after {len(rows)} of {len(jobs)} trials; their directories are in {out} "
            f"(`--collect` makes the tables from them)",
            file=sys.stderr,
        )
        return 130
    order = {(j[0]["id"], j[1], j[2]): i for i, j in enumerate(jobs)}
    rows.sort(key=lambda r: order[(r["operator"], r["scenario"], r["mode"])])
    res: dict[str, Any] = {
        "profile": "kinematic" if a.kinematic else "legged",
        "planner_profile": a.planner_profile,
        "operators": ops,
        "trials": rows,
        "aggregate": aggregate(rows),
    }
    (out / "results.json").write_text(json.dumps(res, indent=2))
    md = tables(res)
    (out / "results.md").write_text(md)
    try:
        from bench.study_figures import study_figures

        for f in study_figures(out):
            print(f"[study] wrote {f}", file=sys.stderr)
    except Exception as exc:  # figures are a convenience; the table stands
        print(f"[study] figures failed: {exc}", file=sys.stderr)
    print(json.dumps(res) if a.json else md)
    return 0


def protocol(a: argparse.Namespace) -> int:
    out = Path(a.out) / "participants"
    out.mkdir(parents=True, exist_ok=True)
    order = trial_order(a.participant, a.seed)
    rec = {"participant": a.participant, "order": order, "trials": []}
    print(f"Participant {a.participant}: 4 trials. Steer with the joystick (L1 deadman, Circle e-stop).")
    for i, (scn, mode) in enumerate(order, 1):
        input(f"Trial {i}/4, target {scn[-2:]}: press Enter to start ")
        port = _free_port()
        s = run_trial_joystick(scn, mode, Path(a.out) / f"{a.participant}-{i}", port)
        answers = []
        for q in QUESTIONS:
            while True:
                ans = input(f"{q}  (1 = strongly disagree ... 7 = strongly agree): ").strip()
                if ans.isdigit() and 1 <= int(ans) <= 7:
                    answers.append(int(ans))
                    break
                print("please answer with a whole number from 1 to 7")
        rec["trials"].append({"scenario": scn, "mode": mode, "likert": answers, "summary": s})
        (out / f"{a.participant}.json").write_text(json.dumps(rec, indent=2))
    print(f"recorded in {out / (a.participant + '.json')}")
    return 0


def run_trial_joystick(scn: str, mode: str, run_dir: Path, port: int) -> dict:
    from deploy.launcher import Launcher, LaunchOptions
    from deploy.stack import load_stack
    from services.common.scenario import load_scenario

    sc = load_scenario(scn)
    opts = LaunchOptions(
        profile="sim",
        duration_s=sc.run.time_limit,
        realtime=True,
        listen=f"tcp/127.0.0.1:{port}",
        run_dir=run_dir,
        quiet=True,
        goal=tuple(sc.goal.pose),
        placeholders={
            "scenario": sc.source,
            "mode": mode,
            "operator": "joystick",
            "duration": repr(sc.run.time_limit),
            "viewer": "--viewer",
            "kinematic": "",
        },
    )
    Launcher(load_stack("sim"), opts).run()
    p = run_dir / "summary.json"
    return json.loads(p.read_text()) if p.exists() else {}


def analyze(path: str) -> int:
    recs = [json.loads(p.read_text()) for p in sorted(Path(path).glob("*.json"))]
    if not recs:
        print(f"tandem experiment study: no participant records in {path}", file=sys.stderr)
        return 2
    res = {}
    for qi, q in enumerate(QUESTIONS):
        for target in ("lab_gA", "lab_gB"):
            sa, ba = [], []
            for r in recs:
                t = {x["mode"]: x["likert"][qi] for x in r["trials"] if x["scenario"] == target}
                if "shared" in t and "baseline" in t:
                    sa.append(t["shared"])
                    ba.append(t["baseline"])
            res[f"{q[:2]} {target}"] = paired_t(sa, ba)
    print(json.dumps(res, indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="tandem experiment study", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--operators", type=int, default=12, help="simulated operators (the paper had 12 subjects)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--kinematic", action="store_true", help="kinematic base (fast profile) instead of the legged stack")
    p.add_argument("--duration", type=float, default=None, help="stack seconds per trial (default: scenario's limit)")
    p.add_argument("--out", default="runs/study", help="output directory")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object on stdout")
    p.add_argument("--jobs", type=int, default=0, help="trials in parallel (default: the number of cores)")
    p.add_argument("--planner-profile", choices=("tandem", "paper"), default="tandem")
    p.add_argument("--modes", type=lambda v: tuple(v.split(",")), default=None, help="e.g. shared (default: both)")
    p.add_argument("--limit", type=int, default=0, help="run only the first N trials (0: all)")
    p.add_argument(
        "--only", type=lambda v: tuple(v.split(",")), default=None, help="only these operators, e.g. S11,S12"
    )
    p.add_argument(
        "--collect", action="store_true", help="rebuild results.json from the trial directories in --out (no runs)"
    )
    p.add_argument(
        "--figures", action="store_true", help="only make Figs. 3-5 from the recordings of a finished study in --out"
    )
    p.add_argument("--protocol", action="store_true", help="run the protocol with a real participant (joystick)")
    p.add_argument("--participant", default="", help="participant id for --protocol")
    p.add_argument("--analyze", default="", metavar="DIR", help="paired t-tests on recorded participants in DIR")
    a = p.parse_args(argv)
    if a.collect:
        return collect_results(a)
    if a.figures:
        from bench.study_figures import study_figures

        for f in study_figures(Path(a.out)):
            print(f)
        return 0
    if a.analyze:
        return analyze(a.analyze)
    if a.protocol:
        if not a.participant:
            print("tandem experiment study: --protocol needs --participant ID", file=sys.stderr)
            return 2
        return protocol(a)
    return simulated(a)


if __name__ == "__main__":
    sys.exit(main())
