import numpy as np
import pytest

from services.go2_bridge.config import Go2BridgeConfig
from services.go2_bridge.core.lowlevel import POS_STOP, JointCommand
from services.go2_bridge.core.remote import RemoteConfig, RemoteError, decode_remote, encode_remote, remote_to_teleop
from services.go2_bridge.core.safety import (
    CommandRejected,
    Mode,
    Preconditions,
    SafetyConfig,
    SafetySupervisor,
    check_command,
)

OK = Preconditions(state_fresh=True, sport_mode_released=True, no_other_lowcmd_writer=True)


def _cmd(**kw):
    base = dict(q=np.zeros(12), dq=np.zeros(12), kp=np.full(12, 20.0), kd=np.ones(12), tau=np.zeros(12))
    base.update(kw)
    return JointCommand(**base)


def _armed(cfg=None):
    s = SafetySupervisor(cfg or SafetyConfig(arm_samples=3))
    for _ in range(3):
        s.decide(OK, None, None, False, False)
    return s


def test_waits_for_preconditions_and_publishes_nothing():
    s = SafetySupervisor(SafetyConfig(arm_samples=5))
    d = s.decide(OK, _cmd(), 0.0, False, False)
    assert d.mode == Mode.WAIT and d.command is None
    sport = Preconditions(state_fresh=True, sport_mode_released=False, no_other_lowcmd_writer=True)
    for _ in range(10):
        d = s.decide(sport, _cmd(), 0.0, False, False)
    assert d.mode == Mode.WAIT and d.command is None and "sport mode" in d.reason
    for _ in range(5):
        d = s.decide(OK, _cmd(), 0.0, False, False)
    assert d.mode == Mode.ACTIVE


def test_persistent_state_crc_failures_refuse_arming_with_the_reason():
    s = SafetySupervisor(SafetyConfig(arm_samples=5))
    bad = Preconditions(
        state_fresh=True,
        sport_mode_released=True,
        no_other_lowcmd_writer=True,
        state_crc_ok=False,
        crc_detail="12 in a row, 12 in all",
    )
    for _ in range(50):
        d = s.decide(bad, _cmd(), 0.0, False, False)
        assert d.mode == Mode.WAIT and d.command is None
    assert "CRC" in d.reason and "12 in a row" in d.reason and "refusing to arm" in d.reason
    d = s.decide(OK, _cmd(), 0.0, False, False)  # good samples again: arms (the fresh run was kept)
    assert d.mode == Mode.ACTIVE


def test_stale_command_damps_at_the_threshold():
    s = _armed()
    assert s.decide(OK, _cmd(), 50.0, False, False).mode == Mode.ACTIVE
    d = s.decide(OK, _cmd(), 50.1, False, False)
    assert d.mode == Mode.DAMPING and (d.command.kp == 0).all() and (d.command.kd > 0).all()
    assert (d.command.q == POS_STOP).all() and (d.command.dq == 0).all()
    assert s.decide(OK, _cmd(), 10.0, True, False).mode == Mode.DAMPING  # sender asks for damping
    stale_state = Preconditions(state_fresh=False, sport_mode_released=True, no_other_lowcmd_writer=True)
    assert s.decide(stale_state, _cmd(), 1.0, False, False).mode == Mode.DAMPING


def test_estop_latches_and_unlatched_option():
    s = _armed()
    assert s.decide(OK, _cmd(), 1.0, False, True).mode == Mode.ESTOP
    assert s.decide(OK, _cmd(), 1.0, False, False).mode == Mode.ESTOP
    s2 = _armed(SafetyConfig(arm_samples=3, estop_latch=False))
    assert s2.decide(OK, _cmd(), 1.0, False, True).mode == Mode.ESTOP
    assert s2.decide(OK, _cmd(), 1.0, False, False).mode == Mode.ACTIVE


def test_out_of_limit_commands_rejected_not_clipped():
    cfg = SafetyConfig()
    with pytest.raises(CommandRejected, match="kp"):
        check_command(_cmd(kp=np.full(12, 1e3)), cfg)
    with pytest.raises(CommandRejected, match="tau"):
        check_command(_cmd(tau=np.full(12, -100.0)), cfg)
    with pytest.raises(CommandRejected, match="q"):
        check_command(_cmd(q=np.full(12, np.inf)), cfg)
    with pytest.raises(ValueError, match="damping_kd"):
        SafetyConfig(damping_kd=0.0)


def test_remote_round_trip_and_mapping():
    raw = encode_remote(("L1", "A"), lx=0.1, rx=1.0, ly=-1.0)
    assert len(raw) == 40
    r = decode_remote(raw)
    assert r.buttons == {"L1", "A"} and r.ly == -1.0
    f = remote_to_teleop(r, RemoteConfig(v_max=0.5, omega_max=1.0))
    assert f["deadman"] and not f["estop"] and f["v"] == pytest.approx(-0.5) and f["omega"] == pytest.approx(-1.0)
    f = remote_to_teleop(decode_remote(encode_remote(("L2", "B"), ly=0.03)), RemoteConfig())
    assert f["estop"] and not f["deadman"] and f["v"] == 0.0  # inside the dead band
    assert decode_remote(bytes(40)).idle


def test_remote_malformed_and_config_errors():
    with pytest.raises(RemoteError, match="40"):
        decode_remote(bytes(39))
    with pytest.raises(RemoteError, match="stick"):
        decode_remote(encode_remote(ly=7.0))
    with pytest.raises(ValueError, match="valid:"):
        RemoteConfig(estop_combo=("L3",))
    with pytest.raises(ValueError, match="motor_map"):
        Go2BridgeConfig(motor_map="0,1,x").validate()
