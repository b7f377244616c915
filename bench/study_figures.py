"""The paper's Figs. 3-5 from a finished study's recordings (``tandem experiment study --figures``).

Reads ``results.json`` and every trial's ``run.mcap`` under the study's directory:

* ``study_fig3_human_velocity.png``: measured vs predicted human velocity (v^H, omega^H) of the
  shared gA trial of the human-like operator with the most deadman releases, spans without a command (lambda = 1,
  adaptation paused) shaded (cf. the paper's Fig. 3).
* ``study_fig4_min_distance.png``: (a) the distance from the base centre to the nearest
  cylinder centre over time, shared and baseline of the same operator and target on one axis,
  with d_th and the footprint's side-on contact distance (r + 0.155 m); (b) every trial's
  minimum footprint clearance, shared and baseline per operator and target, with the contact
  line at 0 (cf. Fig. 4).
* ``study_fig5_theta_hat.png``: theta-hat over time of a Boltzmann operator's shared trial,
  pauses shaded, and that operator's true theta dashed in the same colours (cf. Fig. 5).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["study_figures"]

LABELS = ("theta1_xy", "theta1_yaw", "theta2", "theta3")


def _pick(res: dict, model: str, scenario: str = "lab_gA") -> str | None:
    """The operator of this model with a shared trial on ``scenario``: of the human-like ones the one
    with the most deadman releases per second (so Fig. 3 shows pauses), else the first."""
    ops = [op for op in res["operators"] if op["model"] == model]
    ops.sort(key=lambda op: -float(op.get("deadman_rate", 0.0)))
    for op in ops:
        for t in res["trials"]:
            if t["operator"] == op["id"] and t["scenario"] == scenario and t["mode"] == "shared":
                return str(op["id"])
    return None


def _run(out: Path, op: str, scenario: str, mode: str) -> dict[str, Any] | None:
    from services.recorder.core.summary import collect

    p = out / f"{op}-{scenario}-{mode}" / "run.mcap"
    return collect(p) if p.exists() else None


def study_figures(out: str | Path) -> list[Path]:
    """Write the three figures into ``out`` (the study's --out); returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from services.go2_model.footprint import FOOTPRINT
    from services.recorder.plot import _shade, _spans

    out = Path(out)
    res = json.loads((out / "results.json").read_text())
    files: list[Path] = []
    profile = res.get("profile", "")
    rep = _pick(res, "human") or (res["operators"][0]["id"] if res["operators"] else None)

    d = _run(out, rep, "lab_gA", "shared") if rep else None
    if d is not None and d["status_t"].size:
        t = d["status_t"] - d["status_t"][0]
        spans = _spans(t, d["idle"])
        fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        for i, (lab, unit) in enumerate((("v^H", "m/s"), ("omega^H", "rad/s"))):
            axs[i].plot(t, d["uh_meas"][:, i], label=f"measured {lab} (operator)")
            axs[i].plot(t, d["uh_pred"][:, i], "--", label=f"predicted {lab} (Boltzmann model, theta-hat)")
            axs[i].set_ylabel(f"{lab} [{unit}]")
            _shade(axs[i], spans)
            axs[i].legend(fontsize=7, loc="best")
        axs[1].set_xlabel("t [s]")
        fig.suptitle(f"Fig. 3: measured vs predicted human velocity, {rep} (human-like), gA, shared, {profile}")
        files.append(out / "study_fig3_human_velocity.png")
        fig.savefig(files[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)

    fig, (ax, bx) = plt.subplots(2, 1, figsize=(9, 7))
    r_cyl = 0.125
    for mode, c in (("shared", "tab:blue"), ("baseline", "tab:orange")):
        dm = _run(out, rep, "lab_gA", mode) if rep else None
        if dm is not None and dm["truth_t"].size:
            ax.plot(dm["truth_t"] - dm["truth_t"][0], dm["dmin"], color=c, label=mode)
    ax.axhline(0.5, ls="--", color="tab:red", label="d_th = 0.5 m")
    ax.axhline(
        r_cyl + FOOTPRINT.width / 2, ls=":", color="k", label=f"footprint contact side-on (r + {FOOTPRINT.width / 2} m)"
    )
    ax.set_xlabel("t [s]")
    ax.set_ylabel("base centre to nearest\ncylinder centre [m]")
    ax.set_title(f"(a) {rep}, gA: minimum distance over time, shared and baseline")
    ax.legend(fontsize=7)
    ids = [op["id"] for op in res["operators"]]
    for _k, (mode, c, dx) in enumerate((("shared", "tab:blue", -0.12), ("baseline", "tab:orange", 0.12))):
        for scn, mk in (("lab_gA", "o"), ("lab_gB", "^")):
            xs, ys = [], []
            for t in res["trials"]:
                if t["mode"] == mode and t["scenario"] == scn and t.get("min_clearance_m") is not None:
                    xs.append(ids.index(t["operator"]) + dx)
                    ys.append(t["min_clearance_m"])
            bx.scatter(xs, ys, marker=mk, color=c, label=f"{mode}, {scn[-2:]}", s=22)
    bx.axhline(0.0, ls=":", color="k", label="contact (footprint 0.70 x 0.31 m touches)")
    bx.set_xticks(range(len(ids)), [f"{i}\n{op['model'][:5]}" for i, op in zip(ids, res["operators"], strict=True)])
    bx.tick_params(axis="x", labelsize=7)
    bx.set_ylabel("minimum footprint clearance\nto a cylinder [m]")
    bx.set_title("(b) every trial: minimum footprint clearance, shared vs baseline")
    bx.legend(fontsize=7, ncol=3)
    fig.suptitle(f"Fig. 4: minimum distance to obstacles, {profile} study")
    fig.tight_layout()
    files.append(out / "study_fig4_min_distance.png")
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    bz = _pick(res, "boltzmann")
    d5 = _run(out, bz, "lab_gA", "shared") if bz else None
    if d5 is not None and d5["status_t"].size:
        t = d5["status_t"] - d5["status_t"][0]
        true = next(op["theta"] for op in res["operators"] if op["id"] == bz)
        fig, ax = plt.subplots(figsize=(8, 4))
        for i in range(4):
            (line,) = ax.plot(t, d5["theta"][:, i], label=f"{LABELS[i]}-hat")
            ax.axhline(true[i], ls="--", color=line.get_color(), lw=1, label=f"{LABELS[i]} true")
        _shade(ax, _spans(t, d5["idle"]))
        ax.set_yscale("log")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("theta (log scale)")
        ax.legend(fontsize=7, ncol=2)
        ax.set_title(f"Fig. 5: theta-hat, {bz} (Boltzmann operator of known theta), gA, shared, {profile}")
        files.append(out / "study_fig5_theta_hat.png")
        fig.savefig(files[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
    return files
