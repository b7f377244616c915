"""srb_mpc / wbc nodes: command schedule parsing and the stale-input fallbacks (no Zenoh needed)."""

import pytest

from services.runtime import RuntimeConfig
from services.srb_mpc.core.planner import PlannerConfig
from services.srb_mpc.node import SrbMpcConfig, SrbMpcNode, parse_schedule


def test_schedule_parsing_and_errors():
    assert parse_schedule("2:0.3:0.2, 0:0.1:0") == [(0.0, 0.1, 0.0), (2.0, 0.3, 0.2)]
    assert parse_schedule("") == []
    with pytest.raises(ValueError, match="t:v:omega"):
        parse_schedule("1:2")
    with pytest.raises(ValueError, match="not numbers"):
        parse_schedule("a:b:c")


def test_fixed_schedule_is_followed():
    node = SrbMpcNode(SrbMpcConfig(cmd_schedule="0:0.1:0,2:0.3:0.2"), RuntimeConfig())
    assert node._command(1.0) == (0.1, 0.0)
    assert node._command(2.5) == (0.3, 0.2)


def test_missing_cmd_vel_means_stop():
    node = SrbMpcNode(SrbMpcConfig(), RuntimeConfig())
    assert node._command(1.0) == (0.0, 0.0)
    assert node.stale_cmd == 1


def test_bad_node_config_rejected():
    with pytest.raises(ValueError, match="cmd_schedule"):
        SrbMpcConfig(cmd_schedule="x").validate()
    with pytest.raises(ValueError, match="rate_hz"):
        SrbMpcConfig(rate_hz=0.0).validate()


def test_slowing_for_late_releases_is_one_flag_away():
    """The node's config reaches the planner's: on by default, off with --slow-when-late false."""
    assert SrbMpcNode(SrbMpcConfig(), RuntimeConfig()).planner.cfg.slow_when_late
    off = SrbMpcNode(SrbMpcConfig(slow_when_late=False, late_gap_ok=0.2, late_gap_stop=0.4), RuntimeConfig())
    cfg = off.planner.cfg
    assert (cfg.slow_when_late, cfg.late_gap_ok, cfg.late_gap_stop) == (False, 0.2, 0.4)
    with pytest.raises(ValueError, match="late_gap_ok, late_gap_stop"):
        SrbMpcConfig(late_gap_ok=0.5, late_gap_stop=0.5).validate()
    with pytest.raises(ValueError, match="late_gap_ok, late_gap_stop"):  # the core's own config, the one check
        PlannerConfig(late_gap_ok=0.6)
