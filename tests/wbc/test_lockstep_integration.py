"""Integration through Zenoh in lockstep: router + sim_bridge + srb_mpc + wbc as processes.

Trot at 0.3 m/s for 10 s of stack time: no fall, steady mean velocity within 0.05 m/s.
"""

import argparse

import pytest


@pytest.mark.slow
def test_trot_0p3_for_10s_in_lockstep_over_zenoh():
    from bench.eval_loco import run_processes

    args = argparse.Namespace(
        v=0.3,
        omega=0.0,
        duration=10.0,
        push=0.0,
        push_time=5.0,
        push_duration=0.1,
        cmd_start=1.5,
        steps="",
        settle=2.0,
        start_after=0.5,
        trot_in_place=False,
        timeout=600.0,
        log_level="WARNING",
    )
    m = run_processes(args)
    assert m["truth_samples"] == m["expected_samples"]
    assert not m["fell"]
    assert abs(m["mean_v"] - 0.3) <= 0.05
    assert m["wbc_failures"] == 0 and m["srb_failures"] == 0
