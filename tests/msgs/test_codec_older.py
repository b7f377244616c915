"""Recordings of an earlier build stay readable after fields are appended to a message type."""

import msgpack
import numpy as np
import pytest

import shared_msgs
from shared_msgs.codec import DecodeError, Header
from shared_msgs.planner import PlannerStatus
from shared_msgs.sim import SimTruth


def _drop_tail(msg, n):
    items = msgpack.unpackb(shared_msgs.encode(msg), raw=False)
    return msgpack.packb(items[:-n], use_bin_type=True)


def test_older_message_takes_defaults_for_appended_fields_only_when_asked():
    st = PlannerStatus(header=Header(stamp_ns=5, seq=2, source="planner"), lam=1.0, idle=True, solve_ms=1.5)
    old = _drop_tail(st, 5)  # written before lam, idle, guarded, takeover and reason existed
    with pytest.raises(DecodeError, match="expected"):
        shared_msgs.decode(old, PlannerStatus)  # live input: exact
    with pytest.raises(DecodeError, match="expected"):
        shared_msgs.decode_any(old)
    got = shared_msgs.decode_any(old, older=True)
    assert got.solve_ms == 1.5 and got.lam == 0.35 and got.idle is False and got.header.seq == 2
    assert got.guarded is False and got.takeover is False and got.reason == ""
    tr = SimTruth(header=Header(stamp_ns=1), position=np.array([1.0, 2.0, 0.3]), footprint_clearance=0.2)
    got = shared_msgs.decode_any(_drop_tail(tr, 2), older=True)
    assert got.footprint_clearance == 1e6 and np.array_equal(got.position, [1.0, 2.0, 0.3])


def test_older_does_not_accept_a_message_missing_its_header_or_all_fields():
    st = PlannerStatus(header=Header())
    n_fields = len(msgpack.unpackb(shared_msgs.encode(st), raw=False)) - 5
    with pytest.raises(DecodeError):
        shared_msgs.decode_any(_drop_tail(st, n_fields), older=True)
    with pytest.raises(DecodeError):
        shared_msgs.decode_any(_drop_tail(st, n_fields + 2), older=True)
