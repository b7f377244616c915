"""A run's summary from its recording: the figures `tandem up --json` reports."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .mcap_io import ReadReport, read_run

__all__ = ["summarize", "collect"]


def _rows(x: list[NDArray[np.float64]], n: int) -> NDArray[np.float64]:
    """A list of n-vectors as an (len, n) float array, (0, n) when empty."""
    return np.asarray(x, float).reshape(-1, n)


def collect(mcap_path: str | Path) -> dict[str, Any]:
    """Time series of truth, planner status, teleop and health from a recording.

    ``recording``: what the reading recovered and skipped (:meth:`ReadReport.as_dict`).
    """
    report = ReadReport()
    truth_t: list[float] = []
    pos: list[NDArray[np.float64]] = []
    yaw: list[float] = []
    dmin: list[float] = []
    contacts: list[int] = []
    wall_c: list[int] = []
    fp_obs: list[float] = []
    fp_wall: list[float] = []
    fell: list[bool] = []
    st_t: list[float] = []
    theta: list[NDArray[np.float64]] = []
    uh_pred: list[NDArray[np.float64]] = []
    uh_meas: list[NDArray[np.float64]] = []
    u_r: list[NDArray[np.float64]] = []
    u: list[NDArray[np.float64]] = []
    solve: list[float] = []
    slack: list[float] = []
    lam: list[float] = []
    idle: list[bool] = []
    guarded: list[bool] = []
    takeover: list[bool] = []
    modes: list[str] = []
    misses: list[tuple[float, str, int]] = []  # (t [s], service, new misses since its last health)
    last_misses: dict[str, int] = {}
    failed = 0
    health: dict[str, Any] = {}
    tele_t: list[float] = []
    tele: list[tuple[float, float, bool, bool]] = []
    ended_by: dict[str, Any] | None = None
    for name, m in read_run(
        mcap_path, {"sim/truth", "planner/status", "teleop/command", "health", "mission/stop"}, report=report
    ):
        t = m.header.stamp_ns / 1e9
        if name == "mission/stop":
            ended_by = ended_by or {"reason": m.reason, "by": m.header.source, "t_s": t}
            continue
        if name == "sim/truth":
            if truth_t and t == truth_t[-1]:
                continue
            truth_t.append(t)
            pos.append(np.asarray(m.position[:2], float))
            yaw.append(m.yaw)
            dmin.append(m.min_obstacle_distance)
            contacts.append(m.obstacle_contacts)
            wall_c.append(m.wall_contacts)
            fp_obs.append(m.footprint_clearance)
            fp_wall.append(m.footprint_wall_clearance)
            fell.append(m.fell)
        elif name == "planner/status":
            st_t.append(t)
            theta.append(np.asarray(m.theta_hat, float))
            uh_pred.append(np.asarray(m.u_h_pred, float))
            uh_meas.append(np.asarray(m.u_h_meas, float))
            u_r.append(np.asarray(m.u_r, float))
            u.append(np.asarray(m.u, float))
            solve.append(m.solve_ms)
            slack.append(m.max_slack)
            lam.append(m.lam)
            idle.append(m.idle)
            guarded.append(bool(getattr(m, "guarded", False)))  # older recordings: none recorded
            takeover.append(bool(getattr(m, "takeover", False)))
            modes.append(m.mode)
            failed = max(failed, m.failed_solves)
        elif name == "teleop/command":
            tele_t.append(t)
            tele.append((m.v, m.omega, m.deadman, m.estop))
        elif name.startswith("health/"):
            health[m.service] = m
            n_miss = int(m.deadline_misses)
            if n_miss > last_misses.get(m.service, 0):
                misses.append((m.stack_time_ns / 1e9, m.service, n_miss - last_misses.get(m.service, 0)))
            last_misses[m.service] = max(n_miss, last_misses.get(m.service, 0))
    return {
        "truth_t": np.asarray(truth_t),
        "pos": _rows(pos, 2),
        "yaw": np.asarray(yaw),
        "dmin": np.asarray(dmin),
        "contacts": np.asarray(contacts, int),
        "wall_contacts": np.asarray(wall_c, int),
        "footprint_clearance": np.asarray(fp_obs, float),
        "footprint_wall_clearance": np.asarray(fp_wall, float),
        "fell": np.asarray(fell, bool),
        "status_t": np.asarray(st_t),
        "theta": _rows(theta, 4),
        "uh_pred": _rows(uh_pred, 2),
        "uh_meas": _rows(uh_meas, 2),
        "u_r": _rows(u_r, 2),
        "u": _rows(u, 2),
        "solve_ms": np.asarray(solve),
        "slack": np.asarray(slack),
        "lam": np.asarray(lam),
        "idle": np.asarray(idle, bool),
        "guarded": np.asarray(guarded, bool),
        "takeover": np.asarray(takeover, bool),
        "mode": modes,
        "deadline_misses": misses,
        "failed_solves": failed,
        "health": health,
        "teleop_t": np.asarray(tele_t),
        "teleop": tele,
        "ended_by": ended_by,
        "recording": report.as_dict(),
    }


def planner_events(d: dict[str, Any]) -> dict[str, Any]:
    """How often and how long the planner intervened (from planner/status at 10 Hz): guard ticks,
    takeovers, the operator idle (lambda = 1, adaptation paused), the time in autonomy."""
    t = d["status_t"]
    if not t.size:
        return {}
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.1

    def runs(mask: NDArray[np.bool_]) -> tuple[int, float, float | None]:
        m = np.asarray(mask, bool)
        starts = np.flatnonzero(m & ~np.concatenate([[False], m[:-1]]))
        return int(starts.size), float(np.count_nonzero(m) * dt), float(t[starts[0]]) if starts.size else None

    n_take, s_take, first_take = runs(d["takeover"])
    n_idle, s_idle, _ = runs(d["idle"])
    autonomy = np.array([mo == "autonomy" for mo in d["mode"]], bool)
    n_auto, s_auto, first_auto = runs(autonomy)
    return {
        "guard_ticks": int(np.count_nonzero(d["guarded"])),
        "takeovers": n_take,
        "takeover_s": round(s_take, 2),
        "first_takeover_s": first_take,
        "idle_spans": n_idle,
        "idle_s": round(s_idle, 2),
        "autonomy_spans": n_auto,
        "autonomy_s": round(s_auto, 2),
        "first_autonomy_s": first_auto,
    }


def summarize(
    mcap_path: str | Path,
    goal: tuple[float, float, float],
    tolerance: float = 0.25,
    obstacle_radius_plus: float = 0.2,
    obstacles: NDArray[np.float64] | None = None,
    room: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """reached, time_to_goal_s, min_obstacle_distance_m, collisions, fell, ... of one run."""
    d = collect(mcap_path)
    out: dict[str, Any] = {
        "recorded_truth_samples": int(d["truth_t"].size),
        "ended_by": d["ended_by"] or {"reason": "time limit or stop"},
        "stack_time_s": float(d["truth_t"][-1]) if d["truth_t"].size else 0.0,
        "recording": d["recording"],
    }
    if d["truth_t"].size:
        dist = np.hypot(d["pos"][:, 0] - goal[0], d["pos"][:, 1] - goal[1])
        hit = np.nonzero(dist <= tolerance)[0]
        out["reached"] = bool(hit.size)
        out["time_to_goal_s"] = float(d["truth_t"][hit[0]]) if hit.size else None
        out["final_goal_distance_m"] = float(dist[-1])
        out["min_obstacle_distance_m"] = float(np.min(d["dmin"]))  # base centre to obstacle centre
        # the Go2's footprint (services/go2_model/footprint.py): contacts = ticks with an overlap of the
        # footprint with a cylinder or a wall; clearances signed (negative inside)
        fo, fw = d["footprint_clearance"], d["footprint_wall_clearance"]
        out["contacts"] = int(np.count_nonzero((fo < 0) | (fw < 0)))
        out["min_clearance_m"] = float(np.min(fo)) if fo.size and np.min(fo) < 1e6 else None  # 1e6: none near
        out["min_wall_clearance_m"] = float(np.min(fw)) if fw.size and np.min(fw) < 1e6 else None
        c = d["contacts"] > 0
        out["collisions"] = int(np.count_nonzero(c[1:] & ~c[:-1]) + (1 if c.size and c[0] else 0))
        out["contact_ticks"] = int(np.count_nonzero(c))
        out["fell"] = bool(d["fell"].any())
        w = d["wall_contacts"] > 0
        out["wall_collisions"] = int(np.count_nonzero(w[1:] & ~w[:-1]) + (1 if w.size and w[0] else 0))
        if room is not None:  # (size_x, size_y) of a walled room: the base centre's closest approach to a wall
            p = d["pos"]
            out["min_wall_distance_m"] = float(
                np.min(np.minimum.reduce([p[:, 0], p[:, 1], room[0] - p[:, 0], room[1] - p[:, 1]]))
            )
        out["path_length_m"] = float(np.sum(np.hypot(*np.diff(d["pos"], axis=0).T))) if len(d["pos"]) > 1 else 0.0
        if obstacles is not None and len(obstacles):
            ob = np.asarray(obstacles, float)
            cc = np.hypot(d["pos"][:, None, 0] - ob[None, :, 0], d["pos"][:, None, 1] - ob[None, :, 1]) - ob[None, :, 2]
            out["close_calls"] = int(np.count_nonzero(np.min(cc, axis=1) < obstacle_radius_plus))
    else:
        out.update(
            reached=False,
            time_to_goal_s=None,
            fell=None,
            collisions=None,
            min_obstacle_distance_m=None,
            contacts=None,
            min_clearance_m=None,
        )
    if d["solve_ms"].size:
        s = d["solve_ms"]
        out["planner_solve_ms"] = {
            "median": float(np.median(s)),
            "p95": float(np.percentile(s, 95)),
            "p99": float(np.percentile(s, 99)),
            "max": float(np.max(s)),
        }
        out["theta_hat_final"] = [float(v) for v in d["theta"][-1]]
        out["max_slack"] = float(np.max(d["slack"]))
        out["failed_solves"] = int(d["failed_solves"])
        out["planner_events"] = planner_events(d)
    out["deadline_misses"] = {k: int(h.deadline_misses) for k, h in sorted(d["health"].items())}
    out["bad_messages"] = {k: int(h.bad_messages) for k, h in sorted(d["health"].items())}
    out["compute_ms_p99"] = {k: float(h.compute_ms_p99) for k, h in sorted(d["health"].items())}
    return out
