"""Build typed dataclasses from parsed TOML, checking every key and value in one place.

A dataclass field may carry ``metadata`` with ``min`` / ``max`` (inclusive), ``gt`` (exclusive
lower bound), ``choices`` and ``doc``. Fields without a default are required. Errors name the
dotted key and the rule that failed, so a user can fix the file from the message alone.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, TypeVar

T = TypeVar("T")


class SchemaError(ValueError):
    """A TOML value breaks the schema; ``key`` is dotted, e.g. ``devices.imu.port``."""

    def __init__(self, key: str, rule: str) -> None:
        super().__init__(f"{key}: {rule}" if key else rule)
        self.key = key
        self.rule = rule


def _type_name(tp: Any) -> str:
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    origin = typing.get_origin(tp)
    if origin in (list, tuple):
        return "an array"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return str(tp)


def check_bounds(key: str, value: float, meta: typing.Mapping[str, Any]) -> None:
    """``value`` within the ``min`` / ``max`` / ``gt`` of ``meta``; else a SchemaError."""
    if "min" in meta and value < meta["min"]:
        raise SchemaError(key, f"must be >= {meta['min']}, got {value}")
    if "max" in meta and value > meta["max"]:
        raise SchemaError(key, f"must be <= {meta['max']}, got {value}")
    if "gt" in meta and value <= meta["gt"]:
        raise SchemaError(key, f"must be > {meta['gt']}, got {value}")


def _convert(key: str, tp: Any, value: Any, meta: typing.Mapping[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if origin in (types.UnionType, typing.Union):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(key, args[0], value, meta)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise SchemaError(key, f"must be {_type_name(tp)}, got {type(value).__name__}")
        return build(typing.cast(type, tp), value, key)
    if tp is bool:
        if not isinstance(value, bool):
            raise SchemaError(key, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SchemaError(key, f"must be an integer, got {value!r}")
        check_bounds(key, value, meta)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SchemaError(key, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise SchemaError(key, f"must be finite, got {value!r}")
        check_bounds(key, float(value), meta)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise SchemaError(key, f"must be a string, got {value!r}")
        if any(ord(c) < 0x20 or ord(c) == 0x7F for c in value):
            # NUL cuts a path short in the C library; no name here has a control character.
            raise SchemaError(key, f"must not contain control characters, got {value!r}")
        choices = meta.get("choices")
        if choices is not None and value not in choices:
            raise SchemaError(key, f"must be one of {', '.join(map(repr, choices))}, got {value!r}")
        if meta.get("nonempty") and not value:
            raise SchemaError(key, "must not be empty")
        return value
    if origin is tuple:
        members = typing.get_args(tp)
        if not isinstance(value, list):
            raise SchemaError(key, f"must be an array of {len(members)} values, got {value!r}")
        if len(value) != len(members):
            raise SchemaError(key, f"must have exactly {len(members)} elements, got {len(value)}")
        pairs = enumerate(zip(members, value, strict=True))
        return tuple(_convert(f"{key}[{i}]", a, v, meta) for i, (a, v) in pairs)
    if origin is list:
        (arg,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise SchemaError(key, f"must be an array, got {value!r}")
        return [_convert(f"{key}[{i}]", arg, v, meta) for i, v in enumerate(value)]
    raise SchemaError(key, f"unsupported schema type {tp!r}")  # a bug in the schema, not the file


def build(cls: type[T], data: typing.Mapping[str, Any], prefix: str = "") -> T:
    """Make ``cls`` from ``data``; unknown keys, bad types, ranges and missing values fail."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for name in data:
        if name not in fields:
            key = f"{prefix}.{name}" if prefix else name
            known = ", ".join(sorted(fields))
            raise SchemaError(key, f"unknown key (known keys here: {known})")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        if name in data:
            kwargs[name] = _convert(key, hints[name], data[name], f.metadata)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise SchemaError(key, "required value is missing")
    try:
        return cls(**kwargs)
    except ValueError as exc:  # the dataclass's own cross-field rules (__post_init__)
        raise SchemaError(prefix, str(exc)) from exc


def to_dict(obj: Any) -> dict[str, Any]:
    """Plain dict of a (nested) dataclass, tuples as lists, Nones left out (TOML has no null)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if value is None:
            continue
        if dataclasses.is_dataclass(value):
            out[f.name] = to_dict(value)
        elif isinstance(value, tuple):
            out[f.name] = list(value)
        else:
            out[f.name] = value
    return out


def dumps_toml(data: typing.Mapping[str, Any]) -> str:
    """Nested dicts of scalars and arrays as TOML (configurations, meta.toml): tomli-w, whose
    strings are right for every character (newlines, control characters, beyond the BMP)."""
    import tomli_w

    return tomli_w.dumps(data)
