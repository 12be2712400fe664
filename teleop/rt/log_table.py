"""A channel's messages (JSON or protobuf, decoded by `log_decode`) as one flat table: a column per leaf value,
named by its path and its unit.

Column names: nested keys joined with "." (`measured.force_n.x`), array elements indexed (`q_rad[3]`), a
{sec, nsec} time object one integer column `<key>_ns`. Where no key of the path names a unit already
(`_rad`, `_n`, ...), the unit is appended when it is known: from the JSON Schema's description of that value
(`... [rad]` -> `_rad`) or, for Foxglove's pose and transform schemas, metres for positions and
translations. Protobuf field names carry their unit already (`q_rad`, `force_n`). Every table starts with the
message's `log_time_ns` and `sequence`.
"""

from __future__ import annotations

import re

import numpy as np

from teleop.rt.log_columns import decode_columns
from teleop.rt.log_decode import decoder
from teleop.rt.mcap_log import ChannelMessages, LogChannel, LogMessage

# suffixes that already say a unit (the project names values so: q_rad, force_n, t_s, current_a, ...)
_UNIT_SUFFIX = re.compile(r"_(rad|deg|m|mm|n|nm|a|v|s|ms|us|ns|hz|cycles|turns|kg|mps|radps|pct|c|bytes)$",
                          re.IGNORECASE)
_DESCRIPTION_UNIT = re.compile(r"\[([A-Za-z/ ]{1,12})\]\s*$")  # "... [rad]"; not "[N, N m]" (several units)
_POSE_SCHEMAS = frozenset({"foxglove.PoseInFrame", "foxglove.Pose", "foxglove.PosesInFrame",
                           "foxglove.FrameTransform", "foxglove.FrameTransforms"})
_LENGTH_KEYS = frozenset({"position", "translation"})  # in Foxglove's types, metres
_INDEX = re.compile(r"\[\d+\]")


def _is_time(value) -> bool:
    return isinstance(value, dict) and value.keys() == {"sec", "nsec"} and all(
        isinstance(v, int) and not isinstance(v, bool) for v in value.values())


def flatten(value, prefix: str, out: dict) -> None:
    """Add every leaf of `value` to `out` as path -> scalar (None, bool, int, float or str)."""
    if _is_time(value):
        out[f"{prefix}_ns" if prefix else "time_ns"] = value["sec"] * 1_000_000_000 + value["nsec"]
    elif isinstance(value, dict):
        for key, item in value.items():
            flatten(item, f"{prefix}.{key}" if prefix else str(key), out)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            flatten(item, f"{prefix}[{i}]", out)
    else:
        out[prefix] = value


def _schema_node(schema: dict | None, path: str) -> dict | None:
    """The JSON Schema node describing the value at `path` (indices step into `items`), or None."""
    node = schema
    for key in _INDEX.sub(".[]", path).split("."):
        if not isinstance(node, dict) or not key:
            continue
        if key == "[]":
            node = node.get("items")
        else:
            node = (node.get("properties") or {}).get(key.removesuffix("_ns"))
    return node if isinstance(node, dict) else None


def unit_suffix(channel: LogChannel, path: str) -> str:
    """`_unit` to append to the column `path` of `channel`, or "" (unit unknown or already named)."""
    keys = _INDEX.sub("", path).split(".")
    if any(_UNIT_SUFFIX.search(k) for k in keys):
        return ""
    if channel.schema_name in _POSE_SCHEMAS and _LENGTH_KEYS.intersection(keys):
        return "_m"
    # an array's unit is described on the array, not its items: q_rad[3] is looked up as q_rad
    node = _schema_node(channel.schema, re.sub(r"(\[\d+\])+$", "", path))
    match = _DESCRIPTION_UNIT.search(str((node or {}).get("description", "")))
    if match is None:
        return ""
    return "_" + match.group(1).strip().lower().replace(" ", "").replace("/", "_per_")


def _column_name(channel: LogChannel, path: str) -> str:
    suffix = unit_suffix(channel, path)
    if not suffix:
        return path
    m = re.match(r"^(.*?)((?:\[\d+\])*)$", path)  # the unit goes before the indices: q[3] -> q_rad[3]
    return f"{m.group(1)}{suffix}{m.group(2)}"


class ChannelTable:
    """One channel's messages: columns in first-seen order, one value per message.

    A column is kept as a 1-D numpy array where its values are all numbers of one kind (floats, integers within
    64 bits, or booleans: what the column decoder gives, and what a message-by-message decode gives when no
    message lacks the field), else as a list (text, mixed types, nulls for an absent field). `columns` gives
    every column as a list of Python values, as they were decoded; `column(name)` the array or list as kept.
    """

    def __init__(self, channel: LogChannel, columns: dict[str, np.ndarray | list], undecodable: int):
        self.channel = channel
        self.undecodable = undecodable  # messages that did not decode to an object (counted, left out)
        self._kept = columns
        self._lists: dict[str, list] | None = None

    @property
    def names(self) -> list[str]:
        return list(self._kept)

    def column(self, name: str) -> np.ndarray | list:
        """Column `name` as kept: a numpy array (numbers of one kind) or a list; not to be modified."""
        return self._kept[name]

    @property
    def columns(self) -> dict[str, list]:
        """Every column as a list of Python values (int, float, bool, str or None), made once when asked."""
        if self._lists is None:
            self._lists = {name: (values.tolist() if isinstance(values, np.ndarray) else values)
                           for name, values in self._kept.items()}
        return self._lists

    @property
    def n_rows(self) -> int:
        return len(self._kept["log_time_ns"])

    def numeric(self, name: str) -> np.ndarray | None:
        """Column `name` as float64 (null -> NaN, booleans 0/1), or None when it holds text; a float64 array
        column is given as itself (read-only)."""
        values = self._kept[name]
        if isinstance(values, np.ndarray):
            out = values.view() if values.dtype == np.float64 else values.astype(np.float64)
            out.flags.writeable = False
            return out
        if any(isinstance(v, str) for v in values):
            return None
        return np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)


def as_array(values: list) -> np.ndarray | list:
    """`values` as a numpy array when they are all floats, all booleans or all integers within int64 or uint64
    (`tolist()` gives them back as they were), else the list itself."""
    kinds = set(map(type, values))
    if kinds == {float}:
        return np.array(values, dtype=np.float64)
    if kinds == {bool}:
        return np.array(values, dtype=np.bool_)
    if kinds == {int}:
        for dtype in (np.int64, np.uint64):
            try:
                return np.array(values, dtype=dtype)
            except OverflowError:
                continue
    return values


def _int_column(values: list[int]) -> np.ndarray | list:
    """The messages' log times or sequence numbers as int64, or the list where one is beyond it."""
    try:
        return np.array(values, dtype=np.int64)
    except OverflowError:
        return values


def build_table(channel: LogChannel, messages: list[LogMessage] | ChannelMessages) -> ChannelTable:
    """Decode a channel's messages (LogMessages, or mcap_log.load_by_channel's columns) into a ChannelTable
    (raises log_decode.UndecodableChannel, a ValueError, for an encoding not decoded or an unusable schema)."""
    if not isinstance(messages, ChannelMessages):
        messages = ChannelMessages.of(messages)
    decode = decoder(channel)
    columns = decode_columns(channel, messages.data) if len(messages) else None
    if columns is not None:  # every message decoded at once: the same values, a column at a time
        by_path = {"log_time_ns": _int_column(messages.log_time_ns), "sequence": _int_column(messages.sequence)}
        flatten_columns(columns, "", by_path)
        return _table(channel, by_path, 0)
    by_path: dict[str, list] = {"log_time_ns": [], "sequence": []}  # path -> a value per row so far
    undecodable, n = 0, 0
    for log_time_ns, sequence, data in zip(messages.log_time_ns, messages.sequence, messages.data):
        message = decode(data)  # column-wise as it goes: no per-message dict is kept (a channel can have 1e6)
        if not isinstance(message, dict):
            undecodable += 1
            continue
        row = {"log_time_ns": log_time_ns, "sequence": sequence}
        flatten(message, "", row)
        for path, value in row.items():
            column = by_path.get(path)
            if column is None:
                column = by_path[path] = [None] * n  # a field that first appears now: empty in earlier rows
            column.append(value)
        n += 1
        if len(row) != len(by_path):  # a field this message lacks: empty in this row
            for column in by_path.values():
                if len(column) < n:
                    column.append(None)
    return _table(channel, by_path, undecodable)


def _table(channel: LogChannel, by_path: dict[str, np.ndarray | list], undecodable: int) -> ChannelTable:
    columns = {(path if path in ("log_time_ns", "sequence") else _column_name(channel, path)):
               (values if isinstance(values, np.ndarray) else as_array(values)) for path, values in by_path.items()}
    return ChannelTable(channel, columns, undecodable)


def _is_time_columns(columns) -> bool:
    """log_decode's {sec, nsec} as columns (integers, as _is_time asks of a value)."""
    return isinstance(columns, dict) and columns.keys() == {"sec", "nsec"} and all(
        isinstance(c, np.ndarray) and c.ndim == 1 and c.dtype.kind in "iu" for c in columns.values())


def flatten_columns(columns, prefix: str, out: dict) -> None:
    """`flatten` of every message at once: log_columns' columns to path -> a 1-D array whose `tolist()` is the
    values `flatten` gives each message (Python ints, floats and bools); a time beyond int64 nanoseconds a list
    of Python ints."""
    if _is_time_columns(columns):
        sec, nsec = columns["sec"], columns["nsec"]
        if len(sec) and (np.abs(sec.astype(float)).max() < 9e9 and np.abs(nsec.astype(float)).max() < 1e17):
            ns = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)  # within int64
        else:  # Python's integers, as flatten adds them
            ns = [s * 1_000_000_000 + n for s, n in zip(sec.tolist(), nsec.tolist())]
        out[f"{prefix}_ns" if prefix else "time_ns"] = ns
    elif isinstance(columns, dict):
        for key, item in columns.items():
            flatten_columns(item, f"{prefix}.{key}" if prefix else str(key), out)
    elif columns.ndim == 2:
        for i in range(columns.shape[1]):
            out[f"{prefix}[{i}]"] = columns[:, i]
    else:
        out[prefix] = columns
