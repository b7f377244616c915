"""CPU pinning from the stack file: each loop alone on its core with enough cores, each loop on a
core of its own with the rest on every core on fewer (two), refused (and said why) otherwise."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from deploy.launcher import Launcher, LaunchOptions
from deploy.pinning import plan_pinning
from deploy.stack import ServiceSpec, Stack, StackError, load_stack


def _specs() -> list[ServiceSpec]:
    return [
        ServiceSpec("sim_bridge", "services.sim_bridge", cpu=1),
        ServiceSpec("wbc", "services.wbc", cpu=2),
        ServiceSpec("planner", "services.planner"),
    ]


def test_enough_cores_pin_each_loop_alone_and_the_rest_on_the_others():
    plan = plan_pinning(_specs(), [0, 1, 2, 3])
    assert plan.active
    assert plan.cpus_for("sim_bridge") == frozenset({1}) and plan.cpus_for("wbc") == frozenset({2})
    assert plan.cpus_for("planner") == frozenset({0, 3}) == plan.cpus_for("router")
    assert "sim_bridge on core 1" in plan.message and "[0, 3]" in plan.message


def test_two_cores_give_each_loop_a_core_of_its_own_and_the_rest_every_core():
    plan = plan_pinning(_specs(), [0, 1])
    assert plan.active
    # the loops take the allowed cores in the order of the cores they name: 1, 2 -> 0, 1
    assert plan.cpus_for("sim_bridge") == frozenset({0}) and plan.cpus_for("wbc") == frozenset({1})
    assert plan.cpus_for("planner") == frozenset({0, 1}) == plan.cpus_for("router")
    assert plan.message.startswith("CPU pinning: shared (2 cores allowed, 3 needed")
    assert "sim_bridge on core 0 (core 1 in the stack file), wbc on core 1 (core 2 in" in plan.message
    swapped = [ServiceSpec("sim_bridge", "m", cpu=5), ServiceSpec("wbc", "m", cpu=3)]
    assert plan_pinning(swapped, [0, 1]).cpus_for("wbc") == frozenset({0})


def test_exclusive_pins_nothing_on_two_cores_and_says_why_and_off_never_pins():
    excl = plan_pinning(_specs(), [0, 1], "exclusive")
    assert not excl.active and excl.cpus_for("wbc") is None
    assert "not applied" in excl.message and "2 cores allowed, 3 needed" in excl.message
    assert plan_pinning(_specs(), [0, 1, 2, 3], "exclusive").cpus_for("wbc") == frozenset({2})
    off = plan_pinning(_specs(), [0, 1, 2, 3], "off")
    assert not off.active and "off" in off.message
    with pytest.raises(ValueError, match="mode 'fast'"):
        plan_pinning(_specs(), [0, 1], "fast")


def test_a_missing_core_is_replaced_and_a_shared_core_or_too_few_refused():
    plan = plan_pinning(_specs(), [0, 1, 3, 4])
    assert plan.cpus_for("wbc") == frozenset({0}) and plan.cpus_for("planner") == frozenset({3, 4})
    assert "wbc on core 0 (core 2 in the stack file)" in plan.message
    same = [ServiceSpec("a", "m", cpu=1), ServiceSpec("b", "m", cpu=1)]
    assert "same core" in plan_pinning(same, [0, 1, 2, 3]).message
    one = plan_pinning(_specs(), [0])
    assert not one.active and "1 core allowed for 2 pinned loops" in one.message
    assert plan_pinning([ServiceSpec("a", "m")], [0, 1]).message == ""


def test_the_stack_file_key_is_checked(tmp_path):
    assert {s.name: s.cpu for s in load_stack("sim").services}["wbc"] == 2
    p = tmp_path / "bad.toml"
    p.write_text('[[service]]\nname = "a"\nmodule = "m"\ncpu = "one"\n')
    with pytest.raises(StackError, match="cpu"):
        load_stack(p)


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux affinity")
def test_the_launcher_applies_the_affinity_in_the_child():
    """A real child process started through the launcher's preexec reads back its core."""
    cpus = sorted(os.sched_getaffinity(0))
    launcher = Launcher(Stack("t", ()), LaunchOptions(realtime=True))
    launcher.pins = plan_pinning([ServiceSpec("one", "m", cpu=cpus[-1])], cpus + [10_000])  # pretend: enough
    if not launcher.pins.active:  # pragma: no cover - one-core sandboxes
        pytest.skip("needs two allowed cores")
    out = subprocess.run(
        [sys.executable, "-c", "import os; print(sorted(os.sched_getaffinity(0)))"],
        preexec_fn=launcher._pinned(None, "one"),
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == str([cpus[-1]])
