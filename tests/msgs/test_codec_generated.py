"""The generated per-class codec against the generic one: the same bytes, the same message, the
same error, for every registered type, on random messages and on items with fields replaced by
values of every wrong kind."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shared_msgs as m
from shared_msgs.codec import _decode_fields, _encode_fields

from .test_codec import ALL_TYPES, _equal, messages

# wire values of every kind, valid for some field and wrong for most
WIRE_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**64), 2**64),
    st.floats(width=64),
    st.text(max_size=6),
    st.binary(max_size=40),
    st.lists(st.integers(-3, 14), max_size=3),
    st.lists(st.text(max_size=3), max_size=3),
    st.tuples(
        st.sampled_from(["<f8", "<f4", "|u1", "<i8", "x"]),
        st.lists(st.integers(-1, 13), max_size=3),
        st.binary(max_size=120),
    ).map(list),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _outcome(fn, *args):
    """What ``fn(*args)`` gives: ("ok", value) or (exception type, message)."""
    try:
        return "ok", fn(*args)
    except (m.DecodeError, m.EncodeError) as exc:
        return type(exc).__name__, str(exc)


def _same(a, b) -> bool:
    if a[0] != b[0]:
        return False
    if a[0] != "ok":
        return a[1] == b[1]
    x, y = a[1], b[1]
    if isinstance(x, bytes):
        return x == y
    return (
        type(x) is type(y)
        and _equal(x, y)
        and all(
            getattr(x, f.name).flags.writeable == getattr(y, f.name).flags.writeable
            for f in dataclasses.fields(x)
            if isinstance(getattr(x, f.name), np.ndarray)
        )
    )


def _generic_decode(items, cls):
    return _decode_fields(cls, items, cls.__name__)


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages())
def test_generated_encoder_and_decoder_match_the_generic_code(msg):
    cls = type(msg)
    enc_gen, enc_ref = _outcome(m.encode, msg), _outcome(_encode_fields, msg)
    assert _same(enc_gen, enc_ref)
    items = msgpack.unpackb(enc_ref[1], raw=False)
    assert _same(_outcome(cls._wire_decode, items), _outcome(_generic_decode, items, cls))


@settings(max_examples=2500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages(), st.data())
def test_a_field_replaced_by_any_wire_value_gives_the_generic_result(msg, data):
    """Every item, header included, replaced by a value of any kind: accepted with the same message,
    or rejected with the same error text, by both decoders."""
    cls = type(msg)
    items = msgpack.unpackb(m.encode(msg), raw=False)
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(1, len(items) - 1))
        items[i] = data.draw(WIRE_VALUES)
    if data.draw(st.booleans()) and len(items) > 5:  # sometimes a wrong item count too
        items = items[:-1] if data.draw(st.booleans()) else items + [0]
    assert _same(_outcome(cls._wire_decode, items), _outcome(_generic_decode, items, cls))


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages(), st.data())
def test_a_field_set_to_any_python_value_is_encoded_or_refused_as_the_generic_code_does(msg, data):
    values = st.one_of(
        WIRE_VALUES,
        st.sampled_from([np.float64(1.5), np.int64(3), np.bool_(True), np.float32(np.nan), float("inf"), 2**70]),
        st.sampled_from([np.zeros(3), np.zeros(12), np.zeros((4, 3)), np.zeros(12, np.float32), np.full(12, np.nan)]),
        st.sampled_from([(1, 2), ("a", "b"), ["a", 1]]),
    )
    for _ in range(data.draw(st.integers(1, 2))):
        f = data.draw(st.sampled_from([s.name for s in type(msg)._wire_specs]))
        setattr(msg, f, data.draw(values))
    assert _same(_outcome(m.encode, msg), _outcome(_encode_fields, msg))


@pytest.mark.parametrize("cls", ALL_TYPES, ids=lambda c: c._wire_name)
def test_every_type_has_its_own_codec_and_round_trips_its_defaults(cls):
    default = cls(header=m.Header(stamp_ns=7, seq=3, source="t"))
    data = m.encode(default)
    assert data == _encode_fields(default)
    assert _equal(m.decode(data, cls), default)
    assert cls._wire_decode.__code__.co_filename == f"<shared_msgs codec of {cls._wire_name}>"


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # pytest shows every warning
@pytest.mark.parametrize("cls", ALL_TYPES, ids=lambda c: c._wire_name)
def test_nan_and_inf_at_every_position_of_every_float_array_are_refused(cls):
    """The generated finiteness check (one dot product with zeros per dtype) misses no value:
    NaN, +inf and -inf at each position of each float array, on encode and on decode, named as
    the generic code names them."""
    specs = [s for s in cls._wire_specs if s.check_finite]
    for s in specs:
        shape = tuple(d if d >= 0 else 3 for d in s.shape)
        n = int(np.prod(shape))
        for bad in (np.nan, np.inf, -np.inf):
            for pos in range(n):
                msg = cls(header=m.Header())
                a = np.zeros(n, dtype=s.dtype)
                a[pos] = bad
                # the other float arrays with free shapes get the same size, so every group is populated
                for o in specs:
                    if o is not s and any(d < 0 for d in o.shape):
                        setattr(msg, o.name, np.zeros(tuple(d if d >= 0 else 3 for d in o.shape), dtype=o.dtype))
                setattr(msg, s.name, a.reshape(shape))
                with pytest.raises(m.EncodeError, match=f"{cls.__name__}.{s.name}: contains NaN or inf"):
                    m.encode(msg)
                setattr(msg, s.name, np.zeros(shape, dtype=s.dtype))
                items = msgpack.unpackb(m.encode(msg), raw=False)
                items[5 + cls._wire_specs.index(s)][2] = a.tobytes()
                with pytest.raises(m.DecodeError, match=f"{cls.__name__}.{s.name}: contains NaN or inf"):
                    cls._wire_decode(items)


def test_a_refused_infinite_value_prints_no_numpy_warning():
    """With Python's default warning filters (a service), an infinite value is refused with the
    codec's message and nothing else on stderr."""
    code = (
        "import numpy as np, shared_msgs as m\n"
        "x = m.LowState(header=m.Header()); x.q = np.full(12, np.inf)\n"
        "try:\n    m.encode(x)\nexcept m.EncodeError as e:\n    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-W", "default", "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "LowState.q: contains NaN or inf"
    assert out.stderr == ""
