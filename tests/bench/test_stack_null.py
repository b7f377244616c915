"""The stack bench's baseline stack: the same services as the real one, each run by the null
service, and the optional ones (viewer, ROS 2 bridge) only with their option, as in the stack."""

from bench.stack import null_stack_file
from deploy.stack import load_stack


def test_null_stack_runs_the_same_services_as_the_stack(tmp_path):
    real = load_stack("sim")
    null = load_stack(null_stack_file("sim", tmp_path / "null.toml"))
    for kinematic in (False, True):
        for options in (frozenset(), frozenset({"foxglove"}), frozenset({"ros2", "ros2_operator"})):
            want = [s.name for s in real.for_profile("sim", kinematic, options)]
            got = null.for_profile("sim", kinematic, options)
            assert [s.name for s in got] == want, (kinematic, options)
            assert all(s.module == "bench.stack_null" for s in got)
    assert "viewer" not in [s.name for s in null.for_profile("sim", False)]
