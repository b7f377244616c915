"""Messages: exact round trips, and nothing but DecodeError from bad bytes."""

from __future__ import annotations

import dataclasses

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shared_msgs as m
from shared_msgs.codec import _ARRAY, _BOOL, _FLOAT, _INT, _STR

ALL_TYPES = sorted(m.registry().values(), key=lambda c: c._wire_name)


def _value(spec, draw):
    if spec.kind == _FLOAT:
        return draw(st.floats(min_value=spec.lo, max_value=spec.hi, allow_nan=False, allow_infinity=False, width=64))
    if spec.kind == _INT:
        lo = -(2**63) if spec.lo is None else int(spec.lo)
        hi = 2**63 - 1 if spec.hi is None else int(spec.hi)
        return draw(st.integers(lo, hi))
    if spec.kind == _BOOL:
        return draw(st.booleans())
    if spec.kind == _STR:
        return draw(st.text(max_size=20))
    if spec.kind == _ARRAY:
        shape = tuple(d if d >= 0 else draw(st.integers(0, 5)) for d in spec.shape)
        n = int(np.prod(shape)) if shape else 1
        if spec.dtype.kind == "f":
            vals = draw(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=32), min_size=n, max_size=n))
        elif spec.dtype.kind == "u":
            vals = draw(st.lists(st.integers(0, 255), min_size=n, max_size=n))
        else:
            vals = draw(st.lists(st.integers(-(2**31), 2**31), min_size=n, max_size=n))
        return np.array(vals, dtype=spec.dtype).reshape(shape)
    return draw(st.lists(st.text(max_size=8), max_size=4))


@st.composite
def messages(draw):
    cls = draw(st.sampled_from(ALL_TYPES))
    kw = {s.name: _value(s, draw) for s in cls._wire_specs}
    hdr = m.Header(
        stamp_ns=draw(st.integers(0, 2**62)), seq=draw(st.integers(0, 2**40)), source=draw(st.text(max_size=10))
    )
    return cls(header=hdr, **kw)


def _equal(a, b) -> bool:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                return False
        elif x != y:
            return False
    return True


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages())
def test_every_message_round_trips_exactly(msg):
    data = m.encode(msg)
    back = m.decode(data, type(msg))
    assert _equal(msg, back)
    assert _equal(m.decode_any(data), msg)


@settings(max_examples=1500, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_raise_only_decode_error(data):
    for cls in (m.LowState, m.Clock, m.LidarScan):
        try:
            m.decode(data, cls)
        except m.DecodeError:
            pass


@settings(max_examples=800, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages(), st.data())
def test_mutated_encodings_raise_only_decode_error(msg, data):
    raw = bytearray(m.encode(msg))
    n = data.draw(st.integers(1, 8))
    for _ in range(n):
        op = data.draw(st.sampled_from(["flip", "cut", "insert"]))
        if op == "flip" and raw:
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] ^= data.draw(st.integers(1, 255))
        elif op == "cut" and raw:
            i = data.draw(st.integers(0, len(raw) - 1))
            del raw[i:]
        else:
            i = data.draw(st.integers(0, len(raw)))
            raw[i:i] = bytes([data.draw(st.integers(0, 255))])
    try:
        out = m.decode(bytes(raw), type(msg))
    except m.DecodeError:
        return
    # a mutation that still decodes must give a valid message that re-encodes
    m.encode(out)


def _items(msg):
    return msgpack.unpackb(m.encode(msg), raw=False)


def test_nan_rejected_on_both_sides():
    s = m.LowState(header=m.Header())
    s.q = np.full(12, np.nan)
    with pytest.raises(m.EncodeError, match="q: contains NaN"):
        m.encode(s)
    items = _items(m.LowState(header=m.Header()))
    items[5][2] = np.full(12, np.nan).tobytes()
    with pytest.raises(m.DecodeError, match="q: contains NaN"):
        m.decode(msgpack.packb(items, use_bin_type=True), m.LowState)
    c = m.CmdVel(header=m.Header(), v=float("inf"))
    with pytest.raises(m.EncodeError, match="v: is not finite"):
        m.encode(c)


def test_wrong_shape_dtype_schema_type_are_named():
    s = m.LowState(header=m.Header())
    s.q = np.zeros(11)
    with pytest.raises(m.EncodeError, match=r"q: expected shape \(12,\)"):
        m.encode(s)
    s.q = np.zeros(12, dtype=np.float32)
    with pytest.raises(m.EncodeError, match="q: expected dtype"):
        m.encode(s)
    items = _items(m.CmdVel(header=m.Header()))
    items[1] = 99
    with pytest.raises(m.DecodeError, match="schema version 99"):
        m.decode(msgpack.packb(items), m.CmdVel)
    with pytest.raises(m.DecodeError, match="expected message 'LowState', got 'CmdVel'"):
        m.decode(m.encode(m.CmdVel(header=m.Header())), m.LowState)
    items = _items(m.CmdVel(header=m.Header()))
    items[5] = "fast"
    with pytest.raises(m.DecodeError, match="v: expected a number"):
        m.decode(msgpack.packb(items), m.CmdVel)


def test_every_topic_names_a_registered_type():
    names = set()
    for t in m.topics.ALL:
        assert t.type._wire_name in m.registry()
        assert t.name not in names
        names.add(t.name)
    assert m.topics.key("go2", m.topics.LOW_STATE) == "tandem/go2/go2/low_state"


def test_declared_ranges_are_enforced_both_ways():
    """A scalar declared with a range (Odometry's quality fields) is rejected outside it, on
    encode and on decode, naming the field and the range."""
    ok = m.Odometry(header=m.Header(), fitness=0.5, correspondences=10, wall_drift=0.02)
    assert m.decode(m.encode(ok), m.Odometry).fitness == 0.5
    for field, bad in (("fitness", 1.5), ("fitness", -2.0), ("correspondences", -1), ("wall_drift", -3.0)):
        msg = dataclasses.replace(ok, **{field: bad})
        with pytest.raises(m.EncodeError, match=f"Odometry.{field}: .* is outside"):
            m.encode(msg)
        items = msgpack.unpackb(m.encode(ok), raw=False)
        names = [s.name for s in m.Odometry._wire_specs]
        items[5 + names.index(field)] = bad
        with pytest.raises(m.DecodeError, match=f"Odometry.{field}: .* is outside"):
            m.decode(msgpack.packb(items, use_bin_type=True), m.Odometry)
