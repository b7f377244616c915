"""The operator's HUD line (pure) and the joystick mapping file."""

from __future__ import annotations

import os
from typing import Any

import pytest

from services.teleop.core import HudState, TeleopError, hud_line, intervention, mapping_from_dict
from services.teleop.core.devices import JoystickMapping
from services.teleop.node import check_joystick, load_joystick_map

FRESH = dict(status_age_s=0.05, cmd_age_s=0.05)


def _shared(**kw: Any) -> HudState:
    base: dict[str, Any] = dict(
        mode="shared", lam=0.35, u=(0.18, -0.3), min_barrier_m=0.8, deadman=True, stick_v=0.2, **FRESH
    )
    base.update(kw)
    return HudState(**base)


def test_line_carries_every_field():
    s = _shared(stick_omega=-0.4, stack_time_s=12.34, time_limit_s=60.0, clearance_m=0.42)
    line = hud_line(s)
    for part in ("t  12.3/60 s", "you v +0.20 w -0.40 DEADMAN", "shared lam 0.35", "robot v +0.18 w -0.30"):
        assert part in line, line
    assert "clear 0.42 m" in line
    assert "shared control" in line and "0.35" in line
    assert "\n" not in line


def test_without_truth_the_margin_to_d_th_is_shown():
    assert "to d_th +0.80 m" in hud_line(_shared())


@pytest.mark.parametrize(
    ("kw", "words"),
    [
        (dict(estop=True), "E-STOP"),
        (dict(estop=True, device="joystick", device_lost=True), "JOYSTICK LOST: it disconnected; e-stop latched"),
        (dict(cmd_stop=True, reason="stale_odometry"), "PLANNER STOPPED the robot: no fresh odometry"),
        (dict(cmd_stop=True), "PLANNER STOPPED the robot: no usable plan"),
        (dict(cmd_stop=True, cmd_reason="no_goal"), "PLANNER STOPPED the robot: no goal"),
        (dict(cmd_stop=True, status_age_s=3.0, cmd_reason="odometry_jump"), "STOPPED the robot: odometry jumped"),
        (dict(status_age_s=2.0, cmd_age_s=2.5), "PLANNER SILENT for 2.0 s"),
        (dict(status_age_s=None, cmd_age_s=None), "waiting for the planner"),
        (dict(reason="teleop_fallback", mode="autonomy", lam=1.0), "STALE OPERATOR"),
        (dict(takeover=True, mode="autonomy", lam=1.0), "TAKEOVER"),
        (dict(guarded=True), "GUARD FIRED"),
        (dict(mode="autonomy", lam=1.0), "autonomy mode"),
        (dict(mode="baseline", lam=0.0), "baseline mode"),
        (dict(idle=True, deadman=False, lam=1.0), "idle (deadman released): lambda = 1"),
        (dict(idle=True, lam=1.0), "idle (stick at rest)"),
        (dict(min_barrier_m=0.05), "BARRIER ACTIVE: +0.05 m to d_th"),
        (dict(max_slack=0.01), "CBF slack"),
        (dict(), "shared control: you steer"),
    ],
)
def test_the_reason_in_words(kw, words):
    assert words in intervention(_shared(**kw))
    assert words in hud_line(_shared(**kw))


def test_takeover_outranks_guard_and_estop_outranks_all():
    assert "TAKEOVER" in intervention(_shared(takeover=True, guarded=True))
    assert "E-STOP" in intervention(_shared(estop=True, takeover=True, cmd_stop=True))


def test_control_characters_from_the_bus_never_reach_the_terminal():
    line = hud_line(_shared(mode="shared\x1b[2J", cmd_stop=True, cmd_reason="x\x1b]0;pwned\x07\n"))
    assert "\x1b" not in line and "\x07" not in line and "\n" not in line
    assert "PLANNER STOPPED the robot: x?]0;pwned??" in line


def test_line_is_cut_to_the_terminal():
    line = hud_line(_shared(), width=40)
    assert len(line) == 40 and line.endswith("~")


def test_a_stop_shows_no_numbers_of_the_last_plan():
    line = hud_line(_shared(cmd_stop=True, cmd_reason="stale_odometry"))
    assert "STOP robot v +0.00 w +0.00" in line and "lam" not in line and "+0.18" not in line


def test_stale_status_shows_no_stale_numbers():
    line = hud_line(_shared(status_age_s=3.0, cmd_age_s=3.0))
    assert "planner --" in line and "lam" not in line and "robot v" not in line


def test_mapping_from_dict_and_files(tmp_path):
    assert load_joystick_map("") == JoystickMapping()
    shipped = load_joystick_map("services/teleop/joysticks/dualshock4.toml")
    assert shipped == JoystickMapping()
    xbox = load_joystick_map("services/teleop/joysticks/xbox.toml")
    assert xbox.button_reset == 7 and xbox.deadzone == pytest.approx(0.1)
    assert mapping_from_dict({"axis_v": 4}).axis_v == 4
    for bad, msg in (
        ({"axis_x": 1}, "unknown key 'axis_x'"),
        ({"axis_v": "one"}, "axis_v must be"),
        ({"invert_v": 1}, "invert_v must be true or false"),
        ({"deadzone": 1.5}, "deadzone must be a fraction"),
        ({"axis_v": 3}, "axis_v and axis_omega are both 3"),
        ({"button_estop": 4}, "must differ"),
    ):
        with pytest.raises(TeleopError, match=msg):
            mapping_from_dict(bad)
    f = tmp_path / "bad.toml"
    f.write_text("axis_v = [")
    with pytest.raises(TeleopError, match="cannot read it"):
        load_joystick_map(str(f))
    with pytest.raises(TeleopError, match="no such file"):
        load_joystick_map(str(tmp_path / "none.toml"))


def test_missing_joystick_is_named_at_once(tmp_path):
    with pytest.raises(TeleopError, match="no joystick at .*js9"):
        check_joystick(str(tmp_path / "js9"))


def test_a_file_that_is_no_joystick_is_named(tmp_path):
    f = tmp_path / "js0"
    f.write_bytes(b"")
    with pytest.raises(TeleopError, match="is not a joystick"):
        check_joystick(str(f))
    with pytest.raises(TeleopError, match="is not a joystick"):
        check_joystick("/dev/null")


def test_a_fifo_speaking_the_js_protocol_is_accepted(tmp_path):
    f = tmp_path / "js0"
    os.mkfifo(f)
    check_joystick(str(f))  # a relayed joystick or a test's: no error
