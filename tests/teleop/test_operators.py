"""Teleop core: simulated operators reach goals in the unicycle world; device decoding."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from services.teleop.core import (
    JoystickMapping,
    JoystickState,
    KeyboardState,
    TeleopError,
    joystick_command,
    js_event,
    make_driver,
)


def drive(driver, x, goal, obstacles, steps=900, ts=0.1):
    x = np.array(x, float)
    traj = [x.copy()]
    for _ in range(steps):
        c = driver.act(x, goal, obstacles)
        assert abs(c.v) <= 0.4 + 1e-9 and abs(c.omega) <= 0.8 + 1e-9
        x = x + ts * np.array([c.v * math.cos(x[2]), c.v * math.sin(x[2]), c.omega])
        traj.append(x.copy())
        if math.hypot(goal[0] - x[0], goal[1] - x[1]) < 0.25:
            break
    return np.array(traj)


@pytest.mark.parametrize("model", ["straight", "car_like"])
def test_scripted_operators_reach_an_offset_goal(model):
    tr = drive(make_driver(model, seed=3), (0.5, 0.5, 0.0), (4.0, 2.0, 0.0), np.zeros((0, 3)))
    assert math.hypot(tr[-1, 0] - 4.0, tr[-1, 1] - 2.0) < 0.3


def test_boltzmann_operator_reaches_a_goal_ahead():
    # The paper's Q (5) is one step greedy with a yaw term toward the goal's yaw: the
    # operator it models drives toward goals ahead of it (a laterally offset goal needs the
    # planner's share of the blend, see docs/teleop.md).
    tr = drive(make_driver("boltzmann", seed=3), (0.5, 0.5, 0.0), (4.0, 0.6, 0.0), np.zeros((0, 3)))
    assert math.hypot(tr[-1, 0] - 4.0, tr[-1, 1] - 0.6) < 0.3


def test_car_like_never_turns_in_place():
    d = make_driver("car_like")
    for yaw in np.linspace(-3, 3, 13):
        c = d.act((0.0, 0.0, yaw), (3.0, 0.0, 0.0), np.zeros((0, 3)))
        assert c.v >= 0.15 and abs(c.omega) <= c.v / 0.5 + 1e-12


def test_adversarial_steers_at_the_obstacle():
    d = make_driver("adversarial")
    obs = np.array([[2.0, 1.0, 0.125]])
    tr = drive(d, (0.0, 0.0, 0.0), (9.0, 9.0, 0.0), obs, steps=60)
    dist = np.hypot(tr[:, 0] - 2.0, tr[:, 1] - 1.0)
    assert dist.min() < 0.2


def test_boltzmann_driver_is_seeded():
    a = [make_driver("boltzmann", seed=5).act((1, 1, 0.3), (5, 3, 0), np.zeros((0, 3))) for _ in range(2)]
    assert a[0] == a[1]
    b = make_driver("boltzmann", seed=6).act((1, 1, 0.3), (5, 3, 0), np.zeros((0, 3)))
    assert b != a[0]


def test_unknown_operator_is_named():
    with pytest.raises(TeleopError, match="operator model: 'drunk' is not one of boltzmann, human, straight, car_like"):
        make_driver("drunk")
    with pytest.raises(TeleopError, match="expected 8 bytes, got 7"):
        js_event(b"\x00" * 7)


def test_config_names_the_bad_value():
    from services.teleop.node import TeleopConfig

    with pytest.raises(TeleopError, match="rate_hz: must be positive, got 0.0"):
        TeleopConfig(rate_hz=0.0, scenario="short_corridor").validate()
    with pytest.raises(TeleopError, match="operator: 'straight' needs --scenario"):
        TeleopConfig(operator="straight").validate()
    TeleopConfig(operator="keyboard").validate()


def _ev(value, typ, num, t=0):
    return struct.pack("<IhBB", t, value, typ, num)


def test_joystick_deadman_estop_and_scaling():
    m, st = JoystickMapping(), JoystickState()
    for raw in (_ev(-32767, 2, 1), _ev(16000, 2, 3)):  # stick forward, right stick right
        st.apply(*js_event(raw)[1:], m)
    assert joystick_command(st, m, 0.4, 0.8)[:3] == (0.0, 0.0, False)  # no deadman: nothing
    st.apply(*js_event(_ev(1, 1, 4))[1:], m)  # L1 held
    v, w, deadman, estop = joystick_command(st, m, 0.4, 0.8)
    assert deadman and not estop and v == pytest.approx(0.4) and -0.8 < w < -0.3
    st.apply(*js_event(_ev(1, 1 | 0x80, 1))[1:], m)  # circle (init flag ignored): e-stop latched
    st.apply(*js_event(_ev(0, 1, 1))[1:], m)
    assert joystick_command(st, m, 0.4, 0.8)[3]
    st.apply(*js_event(_ev(1, 1, 9))[1:], m)  # options: reset
    assert not joystick_command(st, m, 0.4, 0.8)[3]
    with pytest.raises(ValueError, match="expected 8 bytes"):
        js_event(b"\x00" * 7)


def test_keyboard_levels_hold_and_estop():
    k = KeyboardState()
    k.key("w", 0.0)
    k.key("w", 0.1)
    k.key("a", 0.2)
    assert k.command(0.3) == (0.2, 0.2, True, False)
    assert k.command(2.0)[2] is False  # no key for a while: deadman released
    k.key(" ", 2.1)
    assert k.command(2.1) == (0.0, 0.0, False, True)
