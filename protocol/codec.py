"""msgpack encoding of frozen message dataclasses, with validation on decode.

A message is a frozen, slotted dataclass that declares ``TYPE`` and ``VERSION``
class variables. Fields may be ``float`` (finite), ``int``, ``bool``, ``str``,
``bytes`` or ``numpy.ndarray``. Arrays travel as raw little-endian float64 bytes
plus their shape; a field's ``metadata`` may restrict it:

- ``shape``: a tuple with ``None`` for a free dimension, e.g. ``(None, 6)``;
- ``columns_multiple_of``: the last dimension a positive multiple of this;
- ``choices``: the allowed strings;
- ``min`` / ``max``: bounds for numbers;
- ``max_len``: the longest string or bytes value.
"""
from __future__ import annotations

import dataclasses
import enum
import math
import typing
from functools import cache
from typing import Any, TypeVar

import msgpack
import numpy as np

from .errors import ProtocolError

MAX_PAYLOAD_BYTES = 4 * 1024 * 1024
MAX_STR_LEN = 256 * 1024
_F8 = np.dtype("<f8")

M = TypeVar("M")


@dataclasses.dataclass(frozen=True, slots=True)
class _FieldSpec:
    name: str
    kind: type
    shape: tuple[int | None, ...] | None
    choices: tuple[str, ...] | None
    lo: float | None
    hi: float | None
    max_len: int
    columns_multiple_of: int | None = None


@cache
def _specs(cls: type) -> tuple[_FieldSpec, ...]:
    hints = typing.get_type_hints(cls)
    specs = []
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        md = f.metadata
        choices = md.get("choices")
        if isinstance(kind, type) and issubclass(kind, enum.StrEnum):
            choices = tuple(e.value for e in kind)
        specs.append(_FieldSpec(
            name=f.name, kind=kind, shape=md.get("shape"), choices=choices,
            lo=md.get("min"), hi=md.get("max"), max_len=md.get("max_len", MAX_STR_LEN),
            columns_multiple_of=md.get("columns_multiple_of")))
    return tuple(specs)


def encode(msg: Any) -> bytes:
    """Pack a message dataclass into msgpack bytes."""
    cls = type(msg)
    body: dict[str, Any] = {"_t": cls.TYPE, "_v": cls.VERSION}
    for spec in _specs(cls):
        value = getattr(msg, spec.name)
        if spec.kind is np.ndarray:
            arr = np.ascontiguousarray(value, dtype=_F8)
            body[spec.name] = [list(arr.shape), arr.tobytes()]
        else:
            body[spec.name] = value
    return msgpack.packb(body, use_bin_type=True)


def decode(cls: type[M], payload: bytes | bytearray | memoryview) -> M:
    """Unpack and validate ``payload`` as a ``cls`` message; raise ProtocolError."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ProtocolError("payload", f"{len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    try:
        body = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True,
                               max_bin_len=MAX_PAYLOAD_BYTES, max_str_len=MAX_STR_LEN)
    except Exception as exc:  # msgpack raises many unrelated types
        raise ProtocolError("payload", f"not msgpack ({type(exc).__name__}: {exc})") from None
    if not isinstance(body, dict):
        raise ProtocolError("payload", f"expected a map, got {type(body).__name__}")
    return from_dict(cls, body)


def from_dict(cls: type[M], body: dict[str, Any]) -> M:
    """Validate a decoded map as a ``cls`` message."""
    if body.get("_t") != cls.TYPE:
        raise ProtocolError("_t", f"expected message type {cls.TYPE!r}, got {body.get('_t')!r}")
    if body.get("_v") != cls.VERSION:
        raise ProtocolError("_v", f"unknown version {body.get('_v')!r} (this build reads {cls.VERSION})")
    specs = _specs(cls)
    if len(body) != len(specs) + 2:
        known = {s.name for s in specs} | {"_t", "_v"}
        unknown = sorted(str(k) for k in body if k not in known)
        if unknown:
            raise ProtocolError(unknown[0], "unknown field")
    values = {}
    for spec in specs:
        try:
            value = body[spec.name]
        except KeyError:
            raise ProtocolError(spec.name, "missing field") from None
        values[spec.name] = _check(spec, value)
    return cls(**values)


def _check(spec: _FieldSpec, value: Any) -> Any:
    kind = spec.kind
    if kind is np.ndarray:
        return _check_array(spec, value)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ProtocolError(spec.name, f"expected a number, got {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise ProtocolError(spec.name, f"must be finite, got {value}")
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProtocolError(spec.name, f"expected an integer, got {type(value).__name__}")
    elif kind is bool:
        if not isinstance(value, bool):
            raise ProtocolError(spec.name, f"expected a boolean, got {type(value).__name__}")
        return value
    elif isinstance(kind, type) and issubclass(kind, enum.StrEnum):
        if not isinstance(value, str) or value not in spec.choices:
            raise ProtocolError(spec.name, f"{value!r} is not one of {', '.join(spec.choices)}")
        return kind(value)
    elif kind in (str, bytes):
        if not isinstance(value, kind):
            raise ProtocolError(spec.name, f"expected {kind.__name__}, got {type(value).__name__}")
        if len(value) > spec.max_len:
            raise ProtocolError(spec.name, f"longer than {spec.max_len}")
        if spec.choices is not None and value not in spec.choices:
            raise ProtocolError(spec.name, f"{value!r} is not one of {', '.join(spec.choices)}")
        return value
    else:  # pragma: no cover - a programming error in a message definition
        raise TypeError(f"unsupported field type {kind} for {spec.name}")
    if spec.lo is not None and value < spec.lo:
        raise ProtocolError(spec.name, f"{value} is below the minimum {spec.lo}")
    if spec.hi is not None and value > spec.hi:
        raise ProtocolError(spec.name, f"{value} is above the maximum {spec.hi}")
    return value


def _check_array(spec: _FieldSpec, value: Any) -> np.ndarray:
    if not (isinstance(value, list) and len(value) == 2 and isinstance(value[1], bytes)
            and isinstance(value[0], list)):
        raise ProtocolError(spec.name, "expected an array as [shape, float64 bytes]")
    shape, raw = value
    if not all(isinstance(d, int) and not isinstance(d, bool) and 0 <= d <= 10_000_000 for d in shape):
        raise ProtocolError(spec.name, f"bad shape {shape!r}")
    if spec.shape is not None:
        if len(shape) != len(spec.shape) or any(
                want is not None and want != got for want, got in zip(spec.shape, shape)):
            raise ProtocolError(spec.name, f"shape {tuple(shape)} does not match {spec.shape}")
    m = spec.columns_multiple_of
    if m and (not shape or shape[-1] == 0 or shape[-1] % m):
        raise ProtocolError(spec.name, f"shape {tuple(shape)}: its columns are not a positive multiple of {m}")
    if len(raw) != 8 * math.prod(shape):
        raise ProtocolError(spec.name, f"{len(raw)} bytes do not hold shape {tuple(shape)}")
    arr = np.frombuffer(raw, dtype=_F8).reshape(shape)
    # one reduction instead of an elementwise test: NaN and infinity survive a sum
    # (sums beyond 1e308 are refused too: no field of ours carries such values)
    if arr.size and not math.isfinite(float(np.add.reduce(arr, axis=None))):
        raise ProtocolError(spec.name, "contains NaN or infinity (or values too large to add)")
    return arr


def message(type_name: str, version: int = 1):
    """Class decorator: a frozen, slotted message dataclass with TYPE and VERSION."""
    def wrap(cls):
        cls.TYPE = type_name
        cls.VERSION = version
        cls.__post_init__ = _enum_fields_from_strings
        return dataclasses.dataclass(frozen=True, slots=True)(cls)
    return wrap


def _enum_fields_from_strings(msg: Any) -> None:
    """A message built with a plain string for an enum field holds the enum member
    (ValueError for a string that is none of them)."""
    for name, kind in _enum_fields(type(msg)):
        value = getattr(msg, name)
        if type(value) is not kind:
            object.__setattr__(msg, name, kind(value))


@cache
def _enum_fields(cls: type) -> tuple[tuple[str, type], ...]:
    return tuple((s.name, s.kind) for s in _specs(cls) if isinstance(s.kind, type) and issubclass(s.kind, enum.StrEnum))
