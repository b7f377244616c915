"""``tandem plot RUN_DIR [--compare OTHER_RUN]``: the paper's figures from a recording alone.

* ``trajectory.png``: the lab from above, obstacles with their d_th keep-out circles, path.
* ``fig3_human_velocity.png``: measured vs predicted human velocities (Fig. 3) and lambda,
  with the spans where the operator issued no command shaded (lambda = 1, no adaptation).
* ``fig4_min_distance.png``: minimum centre distance to the nearest obstacle over time against
  d_th, and below it the Go2's footprint clearance to cylinders and walls against the contact
  line, optionally beside a second run (shared vs baseline, Fig. 4).
* ``fig5_theta_hat.png``: the estimated parameters theta-hat over time (Fig. 5), pauses shaded.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from services.common.scenario import Scenario
from shared_msgs.errors import TandemError

__all__ = ["plot_run", "main", "NoRecording", "events", "mark_events"]


class NoRecording(TandemError, FileNotFoundError):
    """The run directory holds no ``run.mcap``."""


def _load_scenario(run_dir: Path) -> Scenario | None:
    from services.common.scenario import load_scenario

    p = run_dir / "scenario.toml"
    return load_scenario(p) if p.exists() else None


def _spans(t: NDArray[np.float64], mask: NDArray[np.bool_]) -> list[tuple[float, float]]:
    """The [start, end) times of the runs of True in ``mask`` sampled at ``t``."""
    spans: list[tuple[float, float]] = []
    start: float | None = None
    for i, on in enumerate(mask):
        if on and start is None:
            start = float(t[i])
        elif not on and start is not None:
            spans.append((start, float(t[i])))
            start = None
    if start is not None:
        spans.append((start, float(t[-1])))
    return spans


def _shade(ax: Any, spans: list[tuple[float, float]], legend: bool = True) -> None:
    """Grey bands where the operator issued no command (lambda = 1, adaptation paused)."""
    for k, (a, b) in enumerate(spans):
        label = f"no command: lambda = 1, adaptation paused ({len(spans)})" if k == 0 and legend else None
        ax.axvspan(a, b, color="0.85", zorder=0, label=label)


THETA_MEANING = (
    "theta1_xy: weight on reaching the goal's position",
    "theta1_yaw: weight on the goal's heading",
    "theta2: weight on command effort",
    "theta3: weight on keeping away from obstacles",
)


def events(d: dict[str, Any]) -> dict[str, Any]:
    """The run's events from :func:`collect`'s series: adaptation pauses (the operator idle), guard
    takeovers and guard interventions (spans / times from planner/status), deadline misses (health)."""
    t = d["status_t"]
    guarded = d.get("guarded", np.zeros(t.size, bool))
    takeover = d.get("takeover", np.zeros(t.size, bool))
    return {
        "pauses": _spans(t, d["idle"]) if t.size else [],
        "takeovers": _spans(t, takeover) if t.size else [],
        "guard_t": t[guarded] if t.size else np.zeros(0),
        "misses": list(d.get("deadline_misses", [])),
    }


def mark_events(ax: Any, ev: dict[str, Any], legend: bool = True) -> None:
    """Shade the pauses (grey) and takeovers (red), draw the guard's interventions (orange lines)
    and the deadline misses (purple triangles at the top), each once in the legend with its count."""
    _shade(ax, ev["pauses"], legend)
    for k, (a, b) in enumerate(ev["takeovers"]):
        label = f"guard takeover: planner drives alone ({len(ev['takeovers'])})" if k == 0 and legend else None
        ax.axvspan(a, b, color="tab:red", alpha=0.18, zorder=0, label=label)
    for k, tg in enumerate(ev["guard_t"]):
        label = f"guard fired: v cut at the inner barrier ({len(ev['guard_t'])} ticks)" if k == 0 and legend else None
        ax.axvline(tg, color="tab:orange", lw=0.6, alpha=0.7, zorder=1, label=label)
    if ev["misses"]:
        n = sum(m[2] for m in ev["misses"])
        services = ", ".join(sorted({m[1] for m in ev["misses"]}))
        tm = [m[0] for m in ev["misses"]]
        ax.plot(
            tm,
            [1.0] * len(tm),
            "v",
            color="tab:purple",
            ms=6,
            transform=ax.get_xaxis_transform(),
            clip_on=False,
            label=f"deadline misses ({n}: {services})" if legend else None,
        )


def plot_run(run_dir: str | Path, compare: str | Path | None = None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .core.summary import collect

    run_dir = Path(run_dir)
    mcap = run_dir / "run.mcap"
    if not mcap.exists():
        raise NoRecording(f"{mcap}: no recording in {run_dir}")
    d = collect(mcap)
    sc = _load_scenario(run_dir)
    d_th = sc.planner.d_th if sc else 0.5
    out = []

    fig, ax = plt.subplots(figsize=(8, 5.5))
    if sc:
        ax.add_patch(plt.Rectangle((0, 0), *sc.world.size, fill=False, lw=2, color="k"))
        for o in sc.world.obstacles:
            ax.add_patch(plt.Circle((o.x, o.y), o.r, color="0.3"))
            ax.add_patch(plt.Circle((o.x, o.y), d_th, fill=False, ls="--", color="tab:red", lw=0.8))
        ax.plot(*sc.robot.start[:2], "go", label="start")
        gx, gy, gyaw = sc.goal.pose
        ax.arrow(gx, gy, 0.3 * np.cos(gyaw), 0.3 * np.sin(gyaw), width=0.03, color="tab:blue")
        ax.plot(gx, gy, "b*", ms=12, label="goal")
    ev = events(d)
    if d["pos"].size:
        ax.plot(d["pos"][:, 0], d["pos"][:, 1], "-", color="tab:orange", label="robot base centre (sim truth)")
        _path_events(ax, d, ev)
    ax.set_aspect("equal")
    ax.set_xlabel("x, room frame [m]")
    ax.set_ylabel("y, room frame [m]")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    ax.set_title(
        f"{sc.name if sc else run_dir.name}: path from above; grey discs obstacles, red dashed their d_th = {d_th} m",
        fontsize=9,
    )
    out.append(run_dir / "trajectory.png")
    fig.savefig(out[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    if d["status_t"].size:
        fig, axs = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True, height_ratios=(2, 2, 1))
        for i, (lab, unit) in enumerate((("v^H", "m/s"), ("omega^H", "rad/s"))):
            axs[i].plot(d["status_t"], d["uh_meas"][:, i], label=f"measured {lab}")
            axs[i].plot(d["status_t"], d["uh_pred"][:, i], "--", label=f"predicted {lab} (Boltzmann model)")
            axs[i].set_ylabel(f"{'forward speed' if i == 0 else 'yaw rate'} {lab} [{unit}]", fontsize=8)
        axs[2].plot(d["status_t"], d["lam"], color="k", label="lambda of (20)")
        axs[2].set_ylim(-0.05, 1.05)
        axs[2].set_ylabel("blend weight lambda\n(0 operator, 1 planner)", fontsize=8)
        for k, a in enumerate(axs):
            mark_events(a, ev, legend=k == 0)
            a.legend(fontsize=7, loc="upper right", framealpha=0.85)
        axs[2].set_xlabel("stack time t [s]")
        fig.suptitle("Human-commanded vs predicted velocities (cf. Fig. 3)")
        out.append(run_dir / "fig3_human_velocity.png")
        fig.savefig(out[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(8, 4))
        labels = ("theta1_xy", "theta1_yaw", "theta2", "theta3")
        for i in range(4):
            ax.plot(d["status_t"], d["theta"][:, i], label=labels[i])
        mark_events(ax, ev)
        ax.set_xlabel("stack time t [s]")
        ax.set_ylabel("estimated weight theta-hat [-]")
        handles, labs = ax.get_legend_handles_labels()
        labs = [THETA_MEANING[labels.index(x)] if x in labels else x for x in labs]
        ax.legend(handles, labs, fontsize=7, framealpha=0.85)
        ax.set_title("Estimated human parameters, PGD (19) (cf. Fig. 5)")
        out.append(run_dir / "fig5_theta_hat.png")
        fig.savefig(out[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)

    if d["truth_t"].size:
        fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        d2 = collect(Path(compare) / "run.mcap") if compare else None
        other = Path(compare).name if compare else ""
        ax.plot(d["truth_t"], d["dmin"], label=run_dir.name)
        bx.plot(d["truth_t"], d["footprint_clearance"], label=f"{run_dir.name}: to a cylinder")
        bx.plot(d["truth_t"], d["footprint_wall_clearance"], lw=0.8, label=f"{run_dir.name}: to a wall")
        if d2 is not None:
            ax.plot(d2["truth_t"], d2["dmin"], label=other)
            bx.plot(d2["truth_t"], d2["footprint_clearance"], label=f"{other}: to a cylinder")
        ax.axhline(d_th, ls="--", color="tab:red", label=f"d_th = {d_th} m: the CBF's keep-out distance")
        ax.set_ylabel("base centre to nearest\nobstacle centre [m]")
        mark_events(ax, ev)
        mark_events(bx, ev, legend=False)
        ax.legend(fontsize=7, framealpha=0.85)
        ax.set_title("Minimum distance to obstacles (cf. Fig. 4)")
        bx.axhline(0.0, ls=":", color="k", label="contact (footprint 0.70 x 0.31 m touches)")
        bx.set_ylabel("footprint clearance\n(0: touching) [m]")
        bx.set_xlabel("stack time t [s]")
        bx.legend(fontsize=8)
        out.append(run_dir / "fig4_min_distance.png")
        fig.savefig(out[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
    return out


def _path_events(ax: Any, d: dict[str, Any], ev: dict[str, Any]) -> None:
    """The events on the path: where the pauses and takeovers were, where the guard fired and misses fell."""
    tt, pos = d["truth_t"], d["pos"]

    def at(t: float) -> NDArray[np.float64]:
        i = int(np.clip(np.searchsorted(tt, t), 0, len(tt) - 1))
        return np.asarray(pos[i], float)

    def seg(spans: list[tuple[float, float]], **kw: Any) -> None:
        for k, (a, b) in enumerate(spans):
            m = (tt >= a) & (tt <= b)
            label = kw.pop("label", None) if k == 0 else None
            ax.plot(pos[m, 0], pos[m, 1], label=label, **kw)

    n_p, n_t = len(ev["pauses"]), len(ev["takeovers"])
    if n_p:
        seg(ev["pauses"], color="0.55", lw=3.5, alpha=0.6, zorder=1, label=f"operator idle, adaptation paused ({n_p})")
    if n_t:
        seg(ev["takeovers"], color="tab:red", lw=3.5, alpha=0.6, zorder=1, label=f"guard takeover ({n_t})")
    if len(ev["guard_t"]):
        g = np.array([at(t) for t in ev["guard_t"]])
        ax.plot(g[:, 0], g[:, 1], "x", color="tab:orange", mew=1.5, label=f"guard fired ({len(g)} ticks)")
    if ev["misses"]:
        m = np.array([at(x[0]) for x in ev["misses"]])
        n = sum(x[2] for x in ev["misses"])
        ax.plot(m[:, 0], m[:, 1], "v", color="tab:purple", label=f"deadline misses ({n})")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="tandem plot", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("run_dir", help="a run directory with run.mcap (and scenario.toml)")
    p.add_argument("--compare", default=None, help="a second run to overlay in the distance figure")
    a = p.parse_args(argv)
    try:
        for f in plot_run(a.run_dir, a.compare):
            print(f)
    except FileNotFoundError as exc:
        print(f"tandem plot: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
