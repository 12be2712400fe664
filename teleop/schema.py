"""Typed, frozen configuration objects built from TOML tables, with errors that name the key.

A config class is a frozen dataclass whose fields carry their constraints in `spec(...)` metadata:

    @dataclass(frozen=True)
    class Gains:
        stiffness_n_per_m: float = spec(gt=0, doc="translational stiffness")
        axes: tuple[float, ...] = spec(length=3, ge=0)

`build(cls, table, where)` checks every key once: an unknown key, a missing key, a wrong type or a value
out of range raises ConfigError naming the file, the dotted key, the value and what was allowed. Checks
that relate several fields live in the class's `__post_init__`, which raises ValueError("key: why").
Nothing past the loader sees a dict.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, Literal

from teleop.errors import ConfigError

_MISSING = dataclasses.MISSING


def spec(
    default: Any = _MISSING,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    length: int | None = None,
    min_length: int | None = None,
    doc: str = "",
):
    """A dataclass field with its constraints (bounds apply to every element of a tuple)."""
    meta = {"gt": gt, "ge": ge, "lt": lt, "le": le, "length": length, "min_length": min_length, "doc": doc}
    if default is _MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _bounds_text(meta: dict) -> str:
    parts = []
    for key, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if meta.get(key) is not None:
            parts.append(f"{sym} {meta[key]:g}")
    return " and ".join(parts)


def _check_number(value: Any, kind: type, meta: dict, key: str, where: str) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and isinstance(value, float)):
        raise ConfigError(f"{where}: {key} = {value!r}: expected {'an integer' if kind is int else 'a number'}")
    if kind is float:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where}: {key} = {value!r}: expected a finite number")
    ok = (
        (meta.get("gt") is None or value > meta["gt"])
        and (meta.get("ge") is None or value >= meta["ge"])
        and (meta.get("lt") is None or value < meta["lt"])
        and (meta.get("le") is None or value <= meta["le"])
    )
    if not ok:
        raise ConfigError(f"{where}: {key} = {value!r}: allowed {_bounds_text(meta)}")
    return value


def _convert(value: Any, tp: Any, meta: dict, key: str, where: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: {key} = {value!r}: expected a table [{key}]")
        return build(tp, value, where, key)
    if tp is float or tp is int:
        return _check_number(value, tp, meta, key, where)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: {key} = {value!r}: expected true or false")
        return value
    if tp is str:
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{where}: {key} = {value!r}: expected a non-empty string")
        return value
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{where}: {key} = {value!r}: allowed {', '.join(repr(a) for a in allowed)}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(value, args[0], meta, key, where)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: {key} = {value!r}: expected an array")
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
            length = meta.get("length")
        else:
            item_types = list(args)
            length = len(args)
        if length is not None and len(value) != length:
            raise ConfigError(f"{where}: {key} = {value!r}: expected an array of {length} elements, got {len(value)}")
        if meta.get("min_length") is not None and len(value) < meta["min_length"]:
            raise ConfigError(f"{where}: {key}: expected at least {meta['min_length']} elements, got {len(value)}")
        return tuple(_convert(v, t, meta, f"{key}[{i}]", where) for i, (v, t) in enumerate(zip(value, item_types)))
    raise TypeError(f"schema type {tp!r} of {key} is not supported")  # a programming error, not a config error


def build(cls: type, table: dict, where: str, prefix: str = ""):
    """Instance of the frozen dataclass `cls` from a TOML table; `where` names the file for messages."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    dotted = (prefix + ".") if prefix else ""
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ConfigError(
            f"{where}: unknown key {dotted}{unknown[0]} = {table[unknown[0]]!r}; "
            f"allowed keys{' in [' + prefix + ']' if prefix else ''}: {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, f in fields.items():
        key = dotted + name
        if name not in table:
            has_default = f.default is not _MISSING or f.default_factory is not _MISSING
            if not has_default:
                doc = f.metadata.get("doc", "")
                raise ConfigError(f"{where}: missing key {key}" + (f" ({doc})" if doc else ""))
            continue
        kwargs[name] = _convert(table[name], hints[name], dict(f.metadata), key, where)
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ConfigError(f"{where}: {dotted}{exc}") from None


def field_bounds_text(cls: type, name: str) -> str:
    """The allowed range of field `name` of a spec()-annotated dataclass, e.g. '>= 1 and <= 1000'."""
    meta = next(f.metadata for f in dataclasses.fields(cls) if f.name == name)
    return _bounds_text(dict(meta))


def validate_instance(obj) -> None:
    """Check an already built dataclass (e.g. one made in code, not from TOML) against its spec() bounds.

    Raises ConfigError '<Class>: <field> = <value>: allowed ...'; call it from __post_init__.
    """
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        meta = dict(f.metadata)
        doc = f" ({meta['doc']})" if meta.get("doc") else ""
        try:
            _convert(getattr(obj, f.name), hints[f.name], meta, f.name, type(obj).__name__)
        except ConfigError as exc:
            raise ConfigError(f"{exc}{doc}") from None


def describe(cls: type, prefix: str = "") -> list[tuple[str, str, str]]:
    """(dotted key, type, constraints and doc) for every field, for help texts and --set checks."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}" if prefix else f.name
        tp = hints[f.name]
        if typing.get_origin(tp) in (typing.Union, types.UnionType):  # an optional table
            inner = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(inner) == 1 and dataclasses.is_dataclass(inner[0]):
                tp = inner[0]
        args = typing.get_args(tp) if typing.get_origin(tp) is tuple else ()
        if dataclasses.is_dataclass(tp):
            rows.extend(describe(tp, key))
        elif len(args) == 2 and args[1] is Ellipsis and dataclasses.is_dataclass(args[0]):
            rows.extend(describe(args[0], f"{key}[]"))  # an array of tables, [[key]]
        else:
            meta = dict(f.metadata)
            rows.append((key, getattr(tp, "__name__", str(tp)), " ".join(filter(None, [_bounds_text(meta), meta.get("doc", "")]))))
    return rows
