"""SCHED_FIFO goes down the stack's priorities only while the needs fit the kernel's RT bandwidth."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from deploy.rt_budget import RT_HEADROOM, plan_fifo, rt_bandwidth
from deploy.stack import StackError, load_stack


def _wanted(stack_name: str, kinematic: bool) -> list[tuple[str, int, float]]:
    st = load_stack(stack_name)
    return st.realtime_needs(st.for_profile("sim", kinematic), kinematic)


def test_two_cores_legged_keep_fifo_for_the_500_hz_path_only():
    plan = plan_fifo(_wanted("sim", kinematic=False), 2, 0.95)
    assert plan.fifo == {"sim_bridge": 70, "wbc": 68, "router": 65}
    assert plan.demoted == ["srb_mpc", "safety", "teleop", "planner", "perception"]
    assert plan.used_cores <= plan.budget_cores == pytest.approx(2 * (0.95 - RT_HEADROOM))
    assert "RT throttling" in plan.message and "srb_mpc" in plan.message
    assert plan.priority("srb_mpc", 60) == 0 and plan.priority("wbc", 68) == 68
    assert plan.priority("recorder", 0) == 0  # never asked for FIFO


def test_two_cores_kinematic_and_four_cores_legged_keep_every_priority():
    for wanted, cores in ((_wanted("sim", kinematic=True), 2), (_wanted("sim", kinematic=False), 4)):
        plan = plan_fifo(wanted, cores, 0.95)
        assert plan.demoted == [] and plan.message == ""
        assert plan.fifo == {n: p for n, p, _ in wanted if p > 0}


def test_below_the_first_misfit_nothing_gets_fifo_even_if_it_would_fit():
    # b does not fit; c would, but at FIFO it would preempt b at normal scheduling
    plan = plan_fifo([("a", 70, 1.0), ("b", 60, 1.0), ("c", 50, 0.01)], 2, 0.95)
    assert plan.fifo == {"a": 70} and plan.demoted == ["b", "c"]


def test_the_kernels_bandwidth_is_read_and_unlimited_means_one(tmp_path):
    (tmp_path / "sched_rt_runtime_us").write_text("950000\n")
    (tmp_path / "sched_rt_period_us").write_text("1000000\n")
    assert rt_bandwidth(str(tmp_path)) == pytest.approx(0.95)
    (tmp_path / "sched_rt_runtime_us").write_text("-1\n")
    assert rt_bandwidth(str(tmp_path)) == 1.0
    assert rt_bandwidth(str(tmp_path / "absent")) == 0.95
    assert 0 < rt_bandwidth() <= 1.0  # this machine's own


def test_cores_needed_must_be_a_number_of_cores(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('name = "x"\n[[service]]\nname = "a"\nmodule = "services.toy"\ncores_needed = "lots"\n')
    with pytest.raises(StackError, match=r"service\[0\]\.cores_needed: expected a number of cores"):
        load_stack(p)
    p.write_text('name = "x"\nrouter = { cores_needed = -1 }\n')
    with pytest.raises(StackError, match=r"router\.cores_needed"):
        load_stack(p)


def test_the_demoted_keep_their_order_by_nice():
    """Left at normal scheduling, the higher priorities get the lower nice (a larger CFS share):
    on two cores the 60 Hz SRB NMPC before the 10 Hz perception; a nice in the stack file wins."""
    plan = plan_fifo(_wanted("sim", kinematic=False), 2, 0.95)
    assert [plan.nice_for(n, 0) for n in plan.demoted] == [-8, -6, -4, -2, 0]
    assert plan.nice_for("srb_mpc", 0) == -8 and plan.nice_for("srb_mpc", 3) == 3
    assert plan.nice_for("wbc", 0) == 0 and plan.nice_for("recorder", 5) == 5  # at FIFO / never asked
    assert "srb_mpc (nice -8)" in plan.message and "perception (nice 0)" in plan.message
    many = plan_fifo([("a", 90, 1.55)] + [(f"s{i}", 80 - i, 0.1) for i in range(6)], 2, 0.95)
    assert [many.nice[f"s{i}"] for i in range(6)] == [-8, -6, -4, -2, 0, 0]


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler") or os.geteuid() != 0, reason="negative nice needs root")
def test_the_launcher_applies_the_demoted_nice_in_the_child():
    """A real child started through the launcher's preexec runs at its rank's nice, read back from the kernel."""
    from deploy.launcher import Launcher, LaunchOptions
    from deploy.stack import Stack

    launcher = Launcher(Stack("t", ()), LaunchOptions(realtime=True))
    launcher.fifo = plan_fifo([("loop", 70, 1.6), ("srb", 60, 0.3), ("slow", 40, 0.2)], 2, 0.95)
    assert launcher.fifo.demoted == ["srb", "slow"]
    got = {}
    for name in ("srb", "slow"):
        nice = launcher._nice(name, 0)
        out = subprocess.run(
            [sys.executable, "-c", "import os; print(os.getpriority(os.PRIO_PROCESS, 0))"],
            preexec_fn=launcher._sched_fn(launcher._prio(name, 50), nice),
            capture_output=True,
            text=True,
            check=True,
        )
        got[name] = int(out.stdout) - os.getpriority(os.PRIO_PROCESS, 0)  # relative to this process
    assert got == {"srb": -8, "slow": -6}
