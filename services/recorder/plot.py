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

__all__ = ["plot_run", "main", "NoRecording"]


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


def _shade(ax: Any, spans: list[tuple[float, float]]) -> None:
    """Grey bands where the operator issued no command (lambda = 1, adaptation paused)."""
    for k, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color="0.85", zorder=0, label="no command: lambda = 1, adaptation paused" if k == 0 else None)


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
    if d["pos"].size:
        ax.plot(d["pos"][:, 0], d["pos"][:, 1], "-", color="tab:orange", label="robot (truth)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"{sc.name if sc else run_dir.name}: path, obstacles and d_th = {d_th} m")
    out.append(run_dir / "trajectory.png")
    fig.savefig(out[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    if d["status_t"].size:
        idle_spans = _spans(d["status_t"], d["idle"])
        fig, axs = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True, height_ratios=(2, 2, 1))
        for i, (lab, unit) in enumerate((("v^H", "m/s"), ("omega^H", "rad/s"))):
            axs[i].plot(d["status_t"], d["uh_meas"][:, i], label=f"measured {lab}")
            axs[i].plot(d["status_t"], d["uh_pred"][:, i], "--", label=f"predicted {lab} (Boltzmann model)")
            axs[i].set_ylabel(f"{lab} [{unit}]")
        axs[2].plot(d["status_t"], d["lam"], color="k", label="lambda of (20)")
        axs[2].set_ylim(-0.05, 1.05)
        axs[2].set_ylabel("lambda")
        for a in axs:
            _shade(a, idle_spans)
            a.legend(fontsize=8)
        axs[2].set_xlabel("t [s]")
        fig.suptitle("Human-commanded vs predicted velocities (cf. Fig. 3)")
        out.append(run_dir / "fig3_human_velocity.png")
        fig.savefig(out[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(8, 4))
        labels = ("theta1_xy", "theta1_yaw", "theta2", "theta3")
        for i in range(4):
            ax.plot(d["status_t"], d["theta"][:, i], label=labels[i])
        _shade(ax, idle_spans)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("theta-hat")
        ax.legend(fontsize=8)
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
        ax.axhline(d_th, ls="--", color="tab:red", label="d_th")
        ax.set_ylabel("base centre to nearest\nobstacle centre [m]")
        ax.legend(fontsize=8)
        ax.set_title("Minimum distance to obstacles (cf. Fig. 4)")
        bx.axhline(0.0, ls=":", color="k", label="contact (footprint 0.70 x 0.31 m touches)")
        bx.set_ylabel("footprint clearance [m]")
        bx.set_xlabel("t [s]")
        bx.legend(fontsize=8)
        out.append(run_dir / "fig4_min_distance.png")
        fig.savefig(out[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
    return out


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
