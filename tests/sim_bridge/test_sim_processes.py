"""The sim bridge as a real process on Zenoh, in lockstep with a PD service; both must exit 0."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import pytest

from tests.conftest import REPO
from tests.conftest import env as _env


def _run_pair(ep: str, tmp: Path, tag: str, duration: float, pd_args: Sequence[str] = (), sim_args: Sequence[str] = ()):
    sim_sum = tmp / f"sim_{tag}.json"
    pd_sum = tmp / f"pd_{tag}.json"
    # client mode: with gossip and multicast off, peers do not reach each other through the router
    common = ["--connect", ep, "--zenoh-mode", "client", "--log-level", "WARNING"]
    sim = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "services.sim_bridge",
            "--scenario",
            "lab_gA",
            "--expect",
            "pd_test",
            "--duration",
            str(duration),
            "--summary",
            str(sim_sum),
            *sim_args,
            *common,
        ],
        cwd=REPO,
        env=_env(),
        stderr=subprocess.PIPE,
        text=True,
    )
    pd = subprocess.Popen(
        [sys.executable, "-m", "tests.sim_bridge.pd_node", "--summary", str(pd_sum), *pd_args, *common],
        cwd=REPO,
        env=_env(),
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _, sim_err = sim.communicate(timeout=150)
        _, pd_err = pd.communicate(timeout=30)
    finally:
        for p in (sim, pd):
            if p.poll() is None:
                p.kill()
    assert sim.returncode == 0, sim_err[-3000:]
    assert pd.returncode == 0, pd_err[-3000:]
    return json.loads(sim_sum.read_text()), json.loads(pd_sum.read_text())


def test_plain_pd_over_zenoh_holds_home_pose_5s_and_is_deterministic(router, tmp_path):
    sim, pd = _run_pair(router.endpoint, tmp_path, "a", 5.0)
    assert sim["final_truth"]["tick"] == 2499  # the state published at the last release
    assert not sim["final_truth"]["fell_latched"] and not pd["fell"]
    assert pd["min_z"] > 0.24
    assert pd["truth_seen"] >= 2490 and pd["lidar_frames"] >= 49
    c = sim["counters"]
    # every tick applies the command of the tick before (the bridge's direct, in-order subscription)
    assert c["cmds_rejected"] == 0 and c["watchdog_trips"] == 0 and c["cmds_accepted"] == 2499
    # a time-varying command: the same digest twice means every tick applied the same command
    sim2, _ = _run_pair(router.endpoint, tmp_path, "b", 1.0, pd_args=["--wiggle", "0.2"])
    sim3, _ = _run_pair(router.endpoint, tmp_path, "c", 1.0, pd_args=["--wiggle", "0.2"])
    assert sim2["core_digest"] == sim3["core_digest"] and sim2["truth_digest"] == sim3["truth_digest"]
    assert sim2["core_digest"] != sim["core_digest"]


def test_watchdog_damps_when_the_controller_goes_silent(router, tmp_path):
    sim, pd = _run_pair(router.endpoint, tmp_path, "w", 1.0, pd_args=["--stop-after-s", "0.5"])
    c = sim["counters"]
    assert c["watchdog_trips"] == 1 and c["mode"] == "watchdog"


def test_forged_replayed_and_zero_stamped_commands_do_not_keep_the_bridge_out_of_its_watchdog(router, tmp_path):
    """After 0.5 s the controller stops and a forger puts, every release, a replay of its last
    command, one stamped 2^62, one stamped 0 by the controller's name and one stamped 0 by a new
    source. The sim must do exactly what it does when the controller simply goes silent."""
    silent, _ = _run_pair(router.endpoint, tmp_path, "s", 1.0, pd_args=["--stop-after-s", "0.5"])
    forged, pd = _run_pair(router.endpoint, tmp_path, "f", 1.0, pd_args=["--stop-after-s", "0.5", "--forge", "true"])
    c = forged["counters"]
    assert c["watchdog_trips"] == 1 and c["mode"] == "watchdog"
    assert forged["core_digest"] == silent["core_digest"]  # the same tick of damping, the same physics
    assert pd["forged_releases"] > 200
    # the replay, the future stamp and the controller's zero stamp are rejected and counted, each
    # release (the new source's zero stamp is admitted, and stale on arrival)
    assert forged["bad_messages"] == 3 * pd["forged_releases"]


def test_kinematic_mode_follows_cmd_vel_over_zenoh(router, tmp_path):
    sim, pd = _run_pair(
        router.endpoint,
        tmp_path,
        "k",
        2.0,
        pd_args=["--cmd-v", "0.3"],
        sim_args=["--kinematic", "--cmd-vel-topic", "planner/cmd_vel"],
    )
    ft = sim["final_truth"]
    # cmd_vel of release 0 is visible from tick 1; the state of tick 999 is the last published
    assert ft["position"][0] == pytest.approx(0.6 + 0.3 * 998 * 0.002, abs=1e-6)
    assert ft["position"][1] == pytest.approx(2.7, abs=1e-9)
    assert sim["counters"]["kinematic"] and pd["lidar_frames"] >= 19
