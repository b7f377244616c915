"""Wire format of every Tandem message: msgpack, with numpy arrays as (dtype, shape, bytes).

A message is a dataclass registered with :func:`message`. Each field is declared with one
of the field helpers below (:func:`f64`, :func:`i64`, :func:`flag`, :func:`text`,
:func:`texts`, :func:`array`), which record its kind, unit and, for arrays, dtype and shape.

On the wire a message is one msgpack array::

    [type_name, schema_version, stamp_ns, seq, source, field_1, ..., field_n]

Decoding validates everything (type name, schema version, field count, kinds, dtypes,
shapes, finiteness) and raises :class:`DecodeError` for anything wrong; encoding validates
the same way and raises :class:`EncodeError`, so no service can publish NaN or a wrong
shape. Nothing is silently fixed.

Each message class gets its own encoder and decoder, generated from its fields when the class
is registered (:func:`_compile`): the same checks, in the same order, with the same errors, as
the generic loops :func:`_encode_fields` and :func:`_decode_fields` (which stay: the reference
the generated code is tested against, and the reader of recordings of earlier builds), but
with each field's kind, dtype, shape and range written into the code instead of looked up per
field. On the 500 Hz path that halves the codec's cost (a ``LowState`` decode 26 -> 12 us,
``tandem bench codec``).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar

import msgpack
import numpy as np
from numpy.typing import NDArray

from .errors import TandemError

__all__ = [
    "SCHEMA_VERSION",
    "Header",
    "DecodeError",
    "EncodeError",
    "message",
    "f64",
    "i64",
    "flag",
    "text",
    "texts",
    "array",
    "encode",
    "decode",
    "decode_any",
    "registry",
]

SCHEMA_VERSION = 2  # 2: Clock.delivered_ticks, per-rate clock keys

T = TypeVar("T")

if TYPE_CHECKING:
    from typing_extensions import dataclass_transform
else:

    def dataclass_transform(**_kw: object) -> Callable[[T], T]:
        """At run time a no-op: the marker only tells type checkers that messages are dataclasses."""
        return lambda f: f


class DecodeError(TandemError, ValueError):
    """Bytes that are not a valid message of the expected type."""


class EncodeError(TandemError, ValueError):
    """A message object that may not be put on the wire (NaN, wrong shape, wrong type)."""


@dataclass
class Header:
    """Carried by every message."""

    schema: int = SCHEMA_VERSION  # wire schema version
    stamp_ns: int = 0  # stack time at which the content is valid / visible [ns]
    seq: int = 0  # per-publisher sequence number
    source: str = ""  # publishing service


# --- field kinds ---------------------------------------------------------------------------

_FLOAT, _INT, _BOOL, _STR, _STRS, _ARRAY = range(6)


def _meta(kind: int, unit: str, doc: str, **extra: Any) -> dict[str, Any]:
    return {"kind": kind, "unit": unit, "doc": doc, **extra}


def f64(default: float = 0.0, unit: str = "", doc: str = "", lo: float | None = None, hi: float | None = None) -> Any:
    """A finite float field; with ``lo`` / ``hi`` a value outside [lo, hi] is rejected both ways."""
    return field(default=default, metadata=_meta(_FLOAT, unit, doc, lo=lo, hi=hi))


def i64(default: int = 0, unit: str = "", doc: str = "", lo: int | None = None, hi: int | None = None) -> Any:
    """A signed 64-bit integer field; with ``lo`` / ``hi`` a value outside [lo, hi] is rejected both ways."""
    return field(default=default, metadata=_meta(_INT, unit, doc, lo=lo, hi=hi))


def flag(default: bool = False, doc: str = "") -> Any:
    """A boolean field."""
    return field(default=default, metadata=_meta(_BOOL, "", doc))


def text(default: str = "", doc: str = "") -> Any:
    """A UTF-8 string field."""
    return field(default=default, metadata=_meta(_STR, "", doc))


def texts(doc: str = "") -> Any:
    """A list-of-strings field."""
    return field(default_factory=list, metadata=_meta(_STRS, "", doc))


def array(dtype: str, shape: tuple[int, ...], unit: str = "", doc: str = "", finite: bool = True) -> Any:
    """A numpy array field; ``-1`` in ``shape`` is a free dimension. Default: zeros (free dims 0)."""
    dt = np.dtype(dtype)
    zero_shape = tuple(0 if s < 0 else s for s in shape)
    return field(
        default_factory=lambda: np.zeros(zero_shape, dtype=dt),
        metadata=_meta(_ARRAY, unit, doc, dtype=dt, shape=tuple(shape), finite=finite),
    )


# --- registry --------------------------------------------------------------------------------

_REGISTRY: dict[str, type] = {}


def _fields(cls: type) -> tuple[dataclasses.Field[Any], ...]:
    """The dataclass fields of a message class."""
    return dataclasses.fields(cls)


def _specs(cls: type) -> tuple[_Spec, ...]:
    """The wire specs :func:`message` attached to a message class."""
    specs: tuple[_Spec, ...] = cls._wire_specs  # type: ignore[attr-defined]
    return specs


@dataclass(frozen=True)
class _Spec:
    name: str
    kind: int
    dtype: np.dtype | None
    shape: tuple[int, ...] | None
    finite: bool
    dtype_str: str = ""
    fixed_shape: list[int] | None = None  # the shape as a list when no dimension is free
    nbytes: int = 0  # for fixed shapes
    check_finite: bool = False  # a float array whose values must be finite
    lo: float | None = None  # scalar fields: the valid range [lo, hi] (None: unbounded)
    hi: float | None = None


@dataclass_transform()
def message(name: str) -> Callable[[type[T]], type[T]]:
    """Class decorator: make a dataclass a wire message called ``name``."""

    def wrap(cls: type[T]) -> type[T]:
        if name in _REGISTRY:
            raise TypeError(f"message name {name!r} registered twice")
        cls = dataclass(cls)
        specs = []
        for f in _fields(cls):
            if f.name == "header":
                continue
            md = f.metadata
            if "kind" not in md:
                raise TypeError(f"{cls.__name__}.{f.name}: declare it with f64/i64/flag/text/texts/array")
            dt, shape = md.get("dtype"), md.get("shape")
            fixed = list(shape) if shape is not None and all(d >= 0 for d in shape) else None
            nbytes = int(np.prod(fixed)) * dt.itemsize if fixed is not None and dt is not None else 0
            specs.append(
                _Spec(
                    f.name,
                    md["kind"],
                    dt,
                    shape,
                    md.get("finite", True),
                    dt.str if dt is not None else "",
                    fixed,
                    nbytes,
                    bool(dt is not None and dt.kind == "f" and md.get("finite", True)),
                    md.get("lo"),
                    md.get("hi"),
                )
            )
        names = [f.name for f in _fields(cls)]
        if names[0] != "header":
            raise TypeError(f"{cls.__name__}: the first field must be `header: Header`")
        cls._wire_name = name  # type: ignore[attr-defined]
        cls._wire_specs = tuple(specs)  # type: ignore[attr-defined]
        cls._wire_encode, cls._wire_decode = _compile(cls, name, tuple(specs))  # type: ignore[attr-defined]
        _REGISTRY[name] = cls
        return cls

    return wrap


def registry() -> dict[str, type]:
    """All registered message types by wire name."""
    return dict(_REGISTRY)


# --- encode ----------------------------------------------------------------------------------


def _check_range(spec: _Spec, v: float, err: type[ValueError], where: str) -> None:
    """A scalar outside its declared [lo, hi] (only fields declared with a range)."""
    if (spec.lo is not None and v < spec.lo) or (spec.hi is not None and v > spec.hi):
        lo = "-inf" if spec.lo is None else spec.lo
        hi = "inf" if spec.hi is None else spec.hi
        raise err(f"{where}.{spec.name}: {v!r} is outside [{lo}, {hi}]")


def _check_array(spec: _Spec, a: Any, err: type[ValueError], where: str) -> NDArray[Any]:
    """Type, dtype and shape of one array field (finiteness is checked per message)."""
    if type(a) is not np.ndarray:
        if not isinstance(a, np.ndarray):
            raise err(f"{where}.{spec.name}: expected numpy array, got {type(a).__name__}")
    if a.dtype != spec.dtype:
        raise err(f"{where}.{spec.name}: expected dtype {spec.dtype}, got {a.dtype}")
    if spec.fixed_shape is not None:
        if a.shape != spec.shape:
            raise err(f"{where}.{spec.name}: expected shape {spec.shape}, got {a.shape}")
    elif (
        spec.shape is None
        or a.ndim != len(spec.shape)
        or any(s >= 0 and s != d for s, d in zip(spec.shape, a.shape, strict=True))
    ):
        raise err(f"{where}.{spec.name}: expected shape {spec.shape}, got {a.shape}")
    return a


def _nonfinite(specs_raws: list[tuple[_Spec, bytes]], err: type[ValueError], where: str) -> None:
    """One finiteness check over all float arrays of a message; on failure, name the field."""
    by_dtype: dict[str, list[bytes]] = {}
    for spec, raw in specs_raws:
        by_dtype.setdefault(spec.dtype_str, []).append(raw)
    for dts, raws in by_dtype.items():
        joined = raws[0] if len(raws) == 1 else b"".join(raws)
        if joined and not np.isfinite(np.frombuffer(joined, dtype=dts)).all():
            for spec, raw in specs_raws:
                if raw and not np.isfinite(np.frombuffer(raw, dtype=spec.dtype_str)).all():
                    raise err(f"{where}.{spec.name}: contains NaN or inf")


def _header_ints(h: Header, where: str) -> tuple[int, int]:
    """The header's stamp and seq as the 64-bit integers the wire carries."""
    stamp, seq = int(h.stamp_ns), int(h.seq)
    if not (_I64_MIN <= stamp <= _I64_MAX and _I64_MIN <= seq <= _I64_MAX):
        raise EncodeError(f"{where}.header: stamp_ns {stamp} / seq {seq} do not fit in a 64-bit integer")
    return stamp, seq


def encode(msg: Any) -> bytes:
    """Message object -> bytes. Raises :class:`EncodeError` on anything invalid."""
    enc = getattr(type(msg), "_wire_encode", None)
    if enc is None:
        raise EncodeError(f"{type(msg).__name__} is not a registered message")
    packed: bytes = enc(msg)
    return packed


def _encode_fields(msg: Any) -> bytes:
    """The generic encoder: what every generated one (:func:`_compile`) does, field by field."""
    cls = type(msg)
    specs = getattr(cls, "_wire_specs", None)
    if specs is None:
        raise EncodeError(f"{cls.__name__} is not a registered message")
    h = msg.header
    where = cls.__name__
    out: list[Any] = [cls._wire_name, SCHEMA_VERSION, *_header_ints(h, where), str(h.source)]
    fl: list[tuple[_Spec, bytes]] = []
    for s in specs:
        v = getattr(msg, s.name)
        k = s.kind
        if k == _FLOAT:
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise EncodeError(f"{where}.{s.name}: expected a number, got {v!r}")
            v = float(v)
            if not math.isfinite(v):
                raise EncodeError(f"{where}.{s.name}: is not finite ({v})")
            if s.lo is not None or s.hi is not None:
                _check_range(s, v, EncodeError, where)
            out.append(v)
        elif k == _ARRAY:
            a = _check_array(s, v, EncodeError, where)
            raw = a.tobytes()
            if s.check_finite:
                fl.append((s, raw))
            out.append([s.dtype_str, s.fixed_shape if s.fixed_shape is not None else list(a.shape), raw])
        elif k == _INT:
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise EncodeError(f"{where}.{s.name}: expected an integer, got {v!r}")
            v = int(v)
            if not _I64_MIN <= v <= _I64_MAX:
                raise EncodeError(f"{where}.{s.name}: {v} does not fit in a 64-bit integer")
            if s.lo is not None or s.hi is not None:
                _check_range(s, v, EncodeError, where)
            out.append(v)
        elif k == _BOOL:
            if not isinstance(v, (bool, np.bool_)):
                raise EncodeError(f"{where}.{s.name}: expected a bool, got {v!r}")
            out.append(bool(v))
        elif k == _STR:
            if not isinstance(v, str):
                raise EncodeError(f"{where}.{s.name}: expected a string, got {v!r}")
            out.append(v)
        else:  # _STRS
            if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v):
                raise EncodeError(f"{where}.{s.name}: expected a list of strings, got {v!r}")
            out.append(list(v))
    if fl:
        _nonfinite(fl, EncodeError, where)
    packed: bytes = msgpack.packb(out, use_bin_type=True)
    return packed


# --- decode ----------------------------------------------------------------------------------

_I64_MIN, _I64_MAX = -(2**63), 2**63 - 1


def _decode_fields(cls: type, items: list[Any], where: str, older: bool = False) -> Any:
    specs = _specs(cls)
    missing = 5 + len(specs) - len(items)
    if older and 0 < missing < len(specs):
        # a message written by an earlier build, before fields were appended: those take their defaults
        # (only for reading recordings; live input must match this build exactly)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        tail = [fields[sp.name] for sp in specs[len(specs) - missing :]]
        if all(f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING for f in tail):
            items = list(items) + [_default_of(f) for f in tail]
    if len(items) != 5 + len(specs):
        raise DecodeError(f"{where}: expected {5 + len(specs)} items, got {len(items)}")
    schema, stamp, seq, source = items[1], items[2], items[3], items[4]
    if schema != SCHEMA_VERSION or isinstance(schema, bool):
        raise DecodeError(f"{where}: schema version {schema!r}, this build speaks {SCHEMA_VERSION}")
    for nm, v in (("stamp_ns", stamp), ("seq", seq)):
        if isinstance(v, bool) or not isinstance(v, int) or not _I64_MIN <= v <= _I64_MAX:
            raise DecodeError(f"{where}.header.{nm}: expected a 64-bit integer, got {v!r}")
    if not isinstance(source, str):
        raise DecodeError(f"{where}.header.source: expected a string, got {source!r}")
    kwargs: dict[str, Any] = {"header": Header(SCHEMA_VERSION, stamp, seq, source)}
    fl: list[tuple[_Spec, bytes]] = []
    for s, v in zip(specs, items[5:], strict=True):
        k = s.kind
        if k == _FLOAT:
            if type(v) is not float:
                if type(v) is not int:
                    raise DecodeError(f"{where}.{s.name}: expected a number, got {type(v).__name__}")
                v = float(v)
            if v - v != 0.0:  # NaN or inf
                raise DecodeError(f"{where}.{s.name}: is not finite ({v})")
            if s.lo is not None or s.hi is not None:
                _check_range(s, v, DecodeError, where)
        elif k == _ARRAY:
            if type(v) is not list or len(v) != 3:
                raise DecodeError(f"{where}.{s.name}: expected [dtype, shape, bytes]")
            dts, shape, raw = v
            if dts != s.dtype_str:
                raise DecodeError(f"{where}.{s.name}: expected dtype {s.dtype_str}, got {dts!r}")
            if type(raw) is not bytes:
                raise DecodeError(f"{where}.{s.name}: array payload is not bytes")
            if s.fixed_shape is not None:
                if shape != s.fixed_shape or any(type(d) is not int for d in shape):
                    raise DecodeError(f"{where}.{s.name}: expected shape {s.shape}, got {shape!r}")
                n_bytes = s.nbytes
            else:
                if (
                    s.shape is None
                    or s.dtype is None
                    or type(shape) is not list
                    or len(shape) != len(s.shape)
                    or not all(type(d) is int and d >= 0 for d in shape)
                    or any(e >= 0 and e != d for e, d in zip(s.shape, shape, strict=True))
                ):
                    raise DecodeError(f"{where}.{s.name}: expected shape {s.shape}, got {shape!r}")
                n = 1
                for d in shape:
                    n *= d
                n_bytes = n * s.dtype.itemsize
            if len(raw) != n_bytes:
                raise DecodeError(f"{where}.{s.name}: {len(raw)} bytes for shape {shape} of {s.dtype}")
            if s.check_finite:
                fl.append((s, raw))
            v = np.frombuffer(raw, dtype=s.dtype).reshape(shape)
        elif k == _INT:
            if isinstance(v, bool) or not isinstance(v, int) or not _I64_MIN <= v <= _I64_MAX:
                raise DecodeError(f"{where}.{s.name}: expected a 64-bit integer, got {v!r}")
            if s.lo is not None or s.hi is not None:
                _check_range(s, v, DecodeError, where)
        elif k == _BOOL:
            if not isinstance(v, bool):
                raise DecodeError(f"{where}.{s.name}: expected a bool, got {v!r}")
        elif k == _STR:
            if not isinstance(v, str):
                raise DecodeError(f"{where}.{s.name}: expected a string, got {type(v).__name__}")
        else:
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                raise DecodeError(f"{where}.{s.name}: expected a list of strings")
        kwargs[s.name] = v
    if fl:
        _nonfinite(fl, DecodeError, where)
    return cls(**kwargs)


def _unpack(data: bytes | bytearray | memoryview) -> list[Any]:
    try:
        items = msgpack.unpackb(bytes(data), raw=False, use_list=True, strict_map_key=True)
    except (ValueError, TypeError, msgpack.UnpackException) as exc:
        # what msgpack raises for bytes that are not one msgpack object: ExtraData, FormatError,
        # StackError (all ValueError), an incomplete input (ValueError), an unhashable or
        # non-string map key (TypeError, ValueError)
        raise DecodeError(f"not a msgpack message: {type(exc).__name__}: {exc}") from None
    if not isinstance(items, list) or not items or not isinstance(items[0], str):
        raise DecodeError("not a Tandem message: expected [type_name, ...]")
    return items


def decode(data: bytes | bytearray | memoryview, cls: type[T], older: bool = False) -> T:
    """Bytes -> message of type ``cls``. Raises :class:`DecodeError` for anything wrong.

    ``older``: as :func:`decode_any` (for reading recordings of an earlier build only).
    """
    items = _unpack(data)
    wire_name = getattr(cls, "_wire_name", None)
    if items[0] != wire_name:
        raise DecodeError(f"expected message {wire_name!r}, got {items[0]!r}")
    msg: T = _decode_fields(cls, items, cls.__name__, older=True) if older else cls._wire_decode(items)  # type: ignore[attr-defined]
    return msg


def decode_any(data: bytes | bytearray | memoryview, older: bool = False) -> Any:
    """Bytes -> message of whatever registered type the bytes name.

    ``older``: also accept a message an earlier build wrote before fields were appended to its type
    (the missing trailing fields take their defaults); for reading recordings, never for live input.
    """
    items = _unpack(data)
    cls = _REGISTRY.get(items[0])
    if cls is None:
        raise DecodeError(f"unknown message type {items[0]!r}")
    if older:
        return _decode_fields(cls, items, cls.__name__, older=True)
    return cls._wire_decode(items)  # type: ignore[attr-defined]


def _default_of(f: dataclasses.Field[Any]) -> Any:
    """The wire value of a field's default (arrays as their encoded form)."""
    if f.default is not dataclasses.MISSING:
        v: Any = f.default
    elif f.default_factory is not dataclasses.MISSING:
        v = f.default_factory()
    else:
        raise DecodeError(f"{f.name}: has no default")
    if isinstance(v, np.ndarray):
        return [v.dtype.str, list(v.shape), v.tobytes()]
    return v


# --- generated codecs ------------------------------------------------------------------------

GENERATED_MODULE = "shared_msgs.codec_generated"
# the finiteness check multiplies by zero: an infinite value makes NaN there, which is how it is
# found (the message is then refused, naming the field); numpy's warning about it says nothing more
warnings.filterwarnings("ignore", "invalid value encountered", RuntimeWarning, r"shared_msgs\.codec_generated")


def _compile(
    cls: type, wire_name: str, specs: tuple[_Spec, ...]
) -> tuple[Callable[[Any], bytes], Callable[[list[Any]], Any]]:
    """The encoder and decoder of one message class, as Python source written from its specs.

    Each is :func:`_encode_fields` / :func:`_decode_fields` unrolled over the class's fields:
    the same checks in the same order with the same messages (a failed finiteness check asks
    :func:`_nonfinite` to name the field, as the generic code does). ``tests/msgs`` checks both
    against the generic code on random and mutated messages."""
    where = cls.__name__
    env: dict[str, Any] = {
        "np": np,
        "math": math,
        "msgpack": msgpack,
        "packb": msgpack.packb,
        "frombuffer": np.frombuffer,
        "isfinite": np.isfinite,
        "ndarray": np.ndarray,
        "Header": Header,
        "DecodeError": DecodeError,
        "EncodeError": EncodeError,
        "_check_range": _check_range,
        "_check_array": _check_array,
        "_nonfinite": _nonfinite,
        "_header_ints": _header_ints,
        "_NUM": (int, float, np.floating, np.integer),
        "_INTS": (int, np.integer),
        "_BOOLS": (bool, np.bool_),
        "I64_MIN": _I64_MIN,
        "I64_MAX": _I64_MAX,
        "SCHEMA": SCHEMA_VERSION,
        "cls": cls,
        "__name__": GENERATED_MODULE,  # what a warning raised in the generated code is attributed to
    }
    for i, sp in enumerate(specs):
        env[f"S{i}"] = sp  # the spec, for the generic helpers on the error paths
        env[f"DT{i}"] = sp.dtype
        env[f"SH{i}"] = sp.shape
        env[f"FX{i}"] = sp.fixed_shape
    W = where

    # -- encoder
    e = [
        "def enc(msg):",
        "    h = msg.header",
        "    stamp, seq = h.stamp_ns, h.seq",
        "    if type(stamp) is not int or type(seq) is not int or not I64_MIN <= stamp <= I64_MAX "
        "or not I64_MIN <= seq <= I64_MAX:",
        f"        stamp, seq = _header_ints(h, {W!r})",
        f"    out = [{wire_name!r}, SCHEMA, stamp, seq, str(h.source)]",
    ]
    fin: list[int] = []
    for i, sp in enumerate(specs):
        n = sp.name
        e.append(f"    v = msg.{n}")
        if sp.kind == _FLOAT:
            e += [
                "    if type(v) is not float:",
                "        if isinstance(v, bool) or not isinstance(v, _NUM):",
                f"            raise EncodeError(f'{W}.{n}: expected a number, got {{v!r}}')",
                "        v = float(v)",
                "    if v - v != 0.0:",
                f"        raise EncodeError(f'{W}.{n}: is not finite ({{v}})')",
            ]
            if sp.lo is not None or sp.hi is not None:
                e.append(f"    _check_range(S{i}, v, EncodeError, {W!r})")
            e.append("    out.append(v)")
        elif sp.kind == _ARRAY:
            if sp.fixed_shape is not None:
                e += [
                    "    if type(v) is not ndarray and not isinstance(v, ndarray):",
                    f"        raise EncodeError(f'{W}.{n}: expected numpy array, got {{type(v).__name__}}')",
                    f"    if v.dtype != DT{i}:",
                    f"        raise EncodeError(f'{W}.{n}: expected dtype {{DT{i}}}, got {{v.dtype}}')",
                    f"    if v.shape != SH{i}:",
                    f"        raise EncodeError(f'{W}.{n}: expected shape {{SH{i}}}, got {{v.shape}}')",
                    f"    r{i} = v.tobytes()",
                    f"    out.append([{sp.dtype_str!r}, FX{i}, r{i}])",
                ]
            else:
                e += [
                    f"    v = _check_array(S{i}, v, EncodeError, {W!r})",
                    f"    r{i} = v.tobytes()",
                    f"    out.append([{sp.dtype_str!r}, list(v.shape), r{i}])",
                ]
            if sp.check_finite:
                fin.append(i)
        elif sp.kind == _INT:
            e += [
                "    if type(v) is not int:",
                "        if isinstance(v, bool) or not isinstance(v, _INTS):",
                f"            raise EncodeError(f'{W}.{n}: expected an integer, got {{v!r}}')",
                "        v = int(v)",
                "    if not I64_MIN <= v <= I64_MAX:",
                f"        raise EncodeError(f'{W}.{n}: {{v}} does not fit in a 64-bit integer')",
            ]
            if sp.lo is not None or sp.hi is not None:
                e.append(f"    _check_range(S{i}, v, EncodeError, {W!r})")
            e.append("    out.append(v)")
        elif sp.kind == _BOOL:
            e += [
                "    if not isinstance(v, _BOOLS):",
                f"        raise EncodeError(f'{W}.{n}: expected a bool, got {{v!r}}')",
                "    out.append(bool(v))",
            ]
        elif sp.kind == _STR:
            e += [
                "    if not isinstance(v, str):",
                f"        raise EncodeError(f'{W}.{n}: expected a string, got {{v!r}}')",
                "    out.append(v)",
            ]
        else:
            e += [
                "    if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v):",
                f"        raise EncodeError(f'{W}.{n}: expected a list of strings, got {{v!r}}')",
                "    out.append(list(v))",
            ]
    e += _finite_check(specs, fin, "EncodeError", W, env)
    e.append("    return packb(out, use_bin_type=True)")

    # -- decoder (items: the unpacked list, its type name already checked)
    n_items = 5 + len(specs)
    d = [
        "def dec(items):",
        f"    if len(items) != {n_items}:",
        f"        raise DecodeError(f'{W}: expected {n_items} items, got {{len(items)}}')",
        "    schema, stamp, seq, source = items[1], items[2], items[3], items[4]",
        "    if schema != SCHEMA or isinstance(schema, bool):",
        f"        raise DecodeError(f'{W}: schema version {{schema!r}}, this build speaks {{SCHEMA}}')",
        "    if type(stamp) is not int or not I64_MIN <= stamp <= I64_MAX:",
        f"        raise DecodeError(f'{W}.header.stamp_ns: expected a 64-bit integer, got {{stamp!r}}')",
        "    if type(seq) is not int or not I64_MIN <= seq <= I64_MAX:",
        f"        raise DecodeError(f'{W}.header.seq: expected a 64-bit integer, got {{seq!r}}')",
        "    if not isinstance(source, str):",
        f"        raise DecodeError(f'{W}.header.source: expected a string, got {{source!r}}')",
    ]
    for i, sp in enumerate(specs):
        n = sp.name
        d.append(f"    v{i} = items[{5 + i}]")
        if sp.kind == _FLOAT:
            d += [
                f"    if type(v{i}) is not float:",
                f"        if type(v{i}) is not int:",
                f"            raise DecodeError(f'{W}.{n}: expected a number, got {{type(v{i}).__name__}}')",
                f"        v{i} = float(v{i})",
                f"    if v{i} - v{i} != 0.0:",
                f"        raise DecodeError(f'{W}.{n}: is not finite ({{v{i}}})')",
            ]
            if sp.lo is not None or sp.hi is not None:
                d.append(f"    _check_range(S{i}, v{i}, DecodeError, {W!r})")
        elif sp.kind == _ARRAY:
            d += [
                f"    if type(v{i}) is not list or len(v{i}) != 3:",
                f"        raise DecodeError('{W}.{n}: expected [dtype, shape, bytes]')",
                f"    dts, shape, r{i} = v{i}",
                f"    if dts != {sp.dtype_str!r}:",
                f"        raise DecodeError(f'{W}.{n}: expected dtype {sp.dtype_str}, got {{dts!r}}')",
                f"    if type(r{i}) is not bytes:",
                f"        raise DecodeError('{W}.{n}: array payload is not bytes')",
            ]
            if sp.fixed_shape is not None:
                ints = " or ".join(f"type(shape[{j}]) is not int" for j in range(len(sp.fixed_shape))) or "False"
                d += [
                    f"    if shape != FX{i} or {ints}:",
                    f"        raise DecodeError(f'{W}.{n}: expected shape {{SH{i}}}, got {{shape!r}}')",
                ]
                d += _byte_count_check(i, str(sp.nbytes), W, n)
                if len(sp.fixed_shape) == 1:
                    d.append(f"    v{i} = frombuffer(r{i}, dtype=DT{i})")
                else:
                    d.append(f"    v{i} = frombuffer(r{i}, dtype=DT{i}).reshape(FX{i})")
            else:
                assert sp.shape is not None and sp.dtype is not None
                nd = len(sp.shape)
                fixed_dims = " or ".join(f"shape[{j}] != {e_}" for j, e_ in enumerate(sp.shape) if e_ >= 0) or "False"
                d += [
                    f"    if type(shape) is not list or len(shape) != {nd} "
                    f"or not all(type(x) is int and x >= 0 for x in shape) or {fixed_dims}:",
                    f"        raise DecodeError(f'{W}.{n}: expected shape {{SH{i}}}, got {{shape!r}}')",
                ]
                d += _byte_count_check(
                    i, " * ".join([f"shape[{j}]" for j in range(nd)] + [str(sp.dtype.itemsize)]), W, n
                )
                d.append(f"    v{i} = frombuffer(r{i}, dtype=DT{i}).reshape(shape)")
        elif sp.kind == _INT:
            d += [
                f"    if type(v{i}) is not int or not I64_MIN <= v{i} <= I64_MAX:",
                f"        raise DecodeError(f'{W}.{n}: expected a 64-bit integer, got {{v{i}!r}}')",
            ]
            if sp.lo is not None or sp.hi is not None:
                d.append(f"    _check_range(S{i}, v{i}, DecodeError, {W!r})")
        elif sp.kind == _BOOL:
            d += [
                f"    if not isinstance(v{i}, bool):",
                f"        raise DecodeError(f'{W}.{n}: expected a bool, got {{v{i}!r}}')",
            ]
        elif sp.kind == _STR:
            d += [
                f"    if not isinstance(v{i}, str):",
                f"        raise DecodeError(f'{W}.{n}: expected a string, got {{type(v{i}).__name__}}')",
            ]
        else:
            d += [
                f"    if not isinstance(v{i}, list) or not all(isinstance(x, str) for x in v{i}):",
                f"        raise DecodeError('{W}.{n}: expected a list of strings')",
            ]
    d += _finite_check(specs, [i for i, sp in enumerate(specs) if sp.check_finite], "DecodeError", W, env)
    kw = "".join(f", {sp.name}=v{i}" for i, sp in enumerate(specs))
    d.append(f"    return cls(header=Header(SCHEMA, stamp, seq, source){kw})")

    src = "\n".join(e) + "\n\n\n" + "\n".join(d) + "\n"
    code = compile(src, f"<shared_msgs codec of {wire_name}>", "exec")
    exec(code, env)
    return env["enc"], env["dec"]


def _byte_count_check(i: int, n_bytes: str, where: str, name: str) -> list[str]:
    """Source lines: array field ``i``'s raw bytes ``r<i>`` must be ``n_bytes`` (an expression) long."""
    return [
        f"    if len(r{i}) != {n_bytes}:",
        f"        raise DecodeError(f'{where}.{name}: {{len(r{i})}} bytes for shape {{shape}} of {{DT{i}}}')",
    ]


def _finite_check(specs: tuple[_Spec, ...], idx: list[int], err: str, where: str, env: dict[str, Any]) -> list[str]:
    """Source lines: one finiteness check per dtype over the raw bytes ``r<i>`` of the float arrays
    ``idx``; on failure :func:`_nonfinite` names the first field at fault, as in the generic code.

    Where every array of a dtype has a fixed shape the check is one dot product with zeros: a
    finite value times 0 is 0, an infinite or NaN one gives NaN, and NaN propagates through the
    sum, so the product is NaN exactly when some value is not finite (``tests/msgs`` puts NaN,
    +inf and -inf at every position of every such array); it costs half of ``isfinite().all()``."""
    if not idx:
        return []
    groups: dict[str, list[int]] = {}
    for i in idx:
        groups.setdefault(specs[i].dtype_str, []).append(i)
    pairs = "[" + ", ".join(f"(S{i}, r{i})" for i in idx) + "]"
    lines = []
    for g, (dts, members) in enumerate(groups.items()):
        joined = f"r{members[0]}" if len(members) == 1 else "b''.join((" + ", ".join(f"r{i}" for i in members) + ",))"
        lines.append(f"    j = {joined}")
        if all(specs[i].fixed_shape is not None for i in members):
            dt = np.dtype(dts)
            env[f"Z{g}"] = np.zeros(sum(specs[i].nbytes for i in members) // dt.itemsize, dtype=dt)
            env[f"D{g}"] = dt
            lines += [
                f"    z = frombuffer(j, dtype=D{g}).dot(Z{g})",
                "    if z != z:",
                f"        _nonfinite({pairs}, {err}, {where!r})",
            ]
        else:
            lines += [
                f"    if j and not isfinite(frombuffer(j, dtype={dts!r})).all():",
                f"        _nonfinite({pairs}, {err}, {where!r})",
            ]
    return lines
