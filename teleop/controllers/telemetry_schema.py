"""What a side records each cycle: channels of named fields with dtype, shape and unit, laid out as one fixed-size
record (a numpy structured dtype) that the loop hands to the recorder process.

A side's core defines its TelemetrySchema; the recorder builds one message type per channel from it and writes
it without knowing the side. Every record also carries the cycle index and its time in integer nanoseconds.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

_DTYPES = ("float64", "float32", "int64", "int32", "int16", "int8", "uint32", "uint16", "uint8", "bool")
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_TOPIC = re.compile(r"^(/[a-z][a-z0-9_]*)+$")
HEADER_FIELDS = (("cycle", np.int64), ("t_ns", np.int64))


@dataclass(frozen=True)
class TelemetryField:
    """One value of a channel: `shape` () for a scalar, (n,) for a row; `unit` as "rad", "N", "A" or "" (none)."""

    name: str
    dtype: str
    shape: tuple[int, ...] = ()
    unit: str = ""
    doc: str = ""

    def __post_init__(self):
        if not _NAME.match(self.name):
            raise ValueError(f"telemetry field name {self.name!r}: lower_snake_case wanted")
        if self.dtype not in _DTYPES:
            raise ValueError(f"telemetry field {self.name!r}: dtype {self.dtype!r} is not one of {', '.join(_DTYPES)}")
        if not (self.shape == () or (len(self.shape) == 1 and isinstance(self.shape[0], int) and self.shape[0] > 0)):
            raise ValueError(f"telemetry field {self.name!r}: shape {self.shape!r} is not () or (n,) with n > 0")


@dataclass(frozen=True)
class TelemetryChannel:
    topic: str
    schema_name: str  # protobuf full name, "package.Name"
    fields: tuple[TelemetryField, ...]

    def __post_init__(self):
        if not _TOPIC.match(self.topic):
            raise ValueError(f"telemetry topic {self.topic!r}: '/a/b' of lower_snake_case parts wanted")
        if not re.match(r"^[a-z_]+(\.[a-z_]+)*\.[A-Z][A-Za-z0-9]*$", self.schema_name):
            raise ValueError(f"telemetry channel {self.topic}: schema name {self.schema_name!r} is not 'pkg.Name'")
        names = [f.name for f in self.fields]
        dup = {n for n in names if names.count(n) > 1}
        if dup or not names or {"timestamp", "cycle"} & set(names):
            raise ValueError(f"telemetry channel {self.topic}: fields {names} must be non-empty and unique, "
                             "without 'timestamp' or 'cycle' (every message has them)")


@dataclass(frozen=True)
class TelemetrySchema:
    """A side's channels; `record_dtype` is the fixed-size record, its fields named "topic:field"."""

    side: str
    channels: tuple[TelemetryChannel, ...]

    def __post_init__(self):
        topics = [c.topic for c in self.channels]
        if not topics or len(set(topics)) != len(topics):
            raise ValueError(f"telemetry schema {self.side!r}: topics {topics} must be non-empty and unique")

    @property
    def record_dtype(self) -> np.dtype:
        return np.dtype(list(HEADER_FIELDS) + [(key(c, f), f.dtype, f.shape) for c in self.channels
                                                for f in c.fields])

    def new_record(self) -> np.ndarray:
        """One zeroed record (a 0-d structured array) for a loop to fill in place each cycle."""
        return np.zeros((), dtype=self.record_dtype)


def key(channel: TelemetryChannel, field: TelemetryField) -> str:
    """The record's field name of `field` on `channel`."""
    return f"{channel.topic}:{field.name}"
