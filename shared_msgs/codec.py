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
"""

from __future__ import annotations

import dataclasses
import math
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


def f64(default: float = 0.0, unit: str = "", doc: str = "") -> Any:
    """A finite float field."""
    return field(default=default, metadata=_meta(_FLOAT, unit, doc))


def i64(default: int = 0, unit: str = "", doc: str = "") -> Any:
    """A signed 64-bit integer field."""
    return field(default=default, metadata=_meta(_INT, unit, doc))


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
                )
            )
        names = [f.name for f in _fields(cls)]
        if names[0] != "header":
            raise TypeError(f"{cls.__name__}: the first field must be `header: Header`")
        cls._wire_name = name  # type: ignore[attr-defined]
        cls._wire_specs = tuple(specs)  # type: ignore[attr-defined]
        _REGISTRY[name] = cls
        return cls

    return wrap


def registry() -> dict[str, type]:
    """All registered message types by wire name."""
    return dict(_REGISTRY)


# --- encode ----------------------------------------------------------------------------------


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


def encode(msg: Any) -> bytes:
    """Message object -> bytes. Raises :class:`EncodeError` on anything invalid."""
    cls = type(msg)
    specs = getattr(cls, "_wire_specs", None)
    if specs is None:
        raise EncodeError(f"{cls.__name__} is not a registered message")
    h = msg.header
    out: list[Any] = [cls._wire_name, SCHEMA_VERSION, int(h.stamp_ns), int(h.seq), str(h.source)]
    where = cls.__name__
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
            out.append(int(v))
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
    msg: T = _decode_fields(cls, items, cls.__name__, older=older)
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
    return _decode_fields(cls, items, cls.__name__, older=older)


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
