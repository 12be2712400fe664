"""What a side records each cycle: channels of named fields with dtype, shape and unit, laid out as one fixed-size
record (a numpy structured dtype) that the loop hands to the recorder process.

A side's core defines its TelemetrySchema; the recorder builds one message type per channel from it and writes
it without knowing the side. Every record also carries the cycle index and its time in integer nanoseconds.

What the recording keeps of a value is decided here, by its unit: a float field is recorded as a float32 rounded
to a multiple of `recording_step(unit)` (STEP_BY_UNIT, powers of two well below what the sensor behind the unit
resolves, so that the low mantissa bits are zero and the compressor takes them away; a row of a compound unit,
a wrench's "N, N m", each part's step on its components); integers, booleans,
NaN and infinities are kept exactly. A channel marked `on_change` is recorded in the cycles where one of its
values differs from the cycle before (and the first): a cycle's value is the channel's newest message at or
before it (for states, counters and codes that stay put for thousands of cycles).
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass

import numpy as np

_DTYPES = ("float64", "float32", "int64", "int32", "int16", "int8", "uint32", "uint16", "uint8", "bool")
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_TOPIC = re.compile(r"^(/[a-z][a-z0-9_]*)+$")
HEADER_FIELDS = (("cycle", np.int64), ("t_ns", np.int64))

# The recording's step per unit, each a power of two, against the finest resolution behind it here:
# rad: 2^-19 = 1.9 urad (an encoder count is 9.6 urad at gear 160, 15 urad at gear 100: 4096 counts per motor
# turn); rad/s: 2^-12 = 0.24 mrad/s (one count per 1 ms cycle is 9.6 mrad/s); A: 2^-9 = 2.0 mA (a CiA 402
# torque setpoint's step, 1 per mille of the rated torque, is ~12 mA here); N: 2^-10 = 0.98 mN and N m: 2^-14 =
# 61 uN m (a JR3 count is full scale / 16384: 6 mN and 0.6 mN m at 100 N, 10 N m); m: 2^-20 = 0.95 um (an
# encoder count is 8 um at the slave's 0.86 m reach); m/s: 2^-12 = 0.24 mm/s (0.24 um per cycle); J: 2^-16 =
# 15 uJ; W: 2^-12 = 0.24 mW; deg: 2^-12 = 0.24 mdeg; unitless (quaternion components, gains, fractions):
# 2^-20 = 0.95e-6 (an orientation to 2 urad); the loss policy's and the passivity layer's damping and
# admittance gains: 2^-20 of their SI unit. A unit not listed is recorded as float32 only.
STEP_BY_UNIT = {
    "rad": 2.0 ** -19, "rad/s": 2.0 ** -12, "A": 2.0 ** -9, "N": 2.0 ** -10, "N m": 2.0 ** -14,
    "m": 2.0 ** -20, "m/s": 2.0 ** -12, "J": 2.0 ** -16, "W": 2.0 ** -12, "deg": 2.0 ** -12, "": 2.0 ** -20,
    "N s/m": 2.0 ** -20, "N m s/rad": 2.0 ** -20, "m/(N s)": 2.0 ** -20, "rad/(N m s)": 2.0 ** -20,
}


def recording_step(unit: str) -> float | None:
    """The step a float of `unit` is recorded to; a compound unit ("N, N m": a wrench's parts) takes its finest
    part's; None for a unit without a step (float32 rounding only)."""
    steps = [STEP_BY_UNIT.get(part.strip()) for part in unit.split(",")]
    return None if None in steps else min(steps)


def recording_steps(unit: str, width: int) -> float | tuple[float, ...] | None:
    """The steps of a row of `width` values: a compound unit whose parts divide the row ("N, N m" of a wrench
    [f, m], "m/s, rad/s" of a twist [v, w]) gives each part's step to its share of consecutive components;
    otherwise recording_step(unit) for all."""
    parts = unit.split(",")
    steps = [STEP_BY_UNIT.get(part.strip()) for part in parts]
    if len(parts) < 2 or None in steps or width % len(parts):
        return recording_step(unit)
    return tuple(s for s in steps for _ in range(width // len(parts)))


@dataclass(frozen=True)
class TelemetryField:
    """One value of a channel: `shape` () for a scalar, (n,) for a row; `unit` as "rad", "N", "A" or "" (none)."""

    name: str
    dtype: str
    shape: tuple[int, ...] = ()
    unit: str = ""
    doc: str = ""

    @property
    def step(self) -> float | tuple[float, ...] | None:
        """The step the recording rounds this field to, one per component for a row of a compound unit
        (recording_steps); None for non-floats (kept exactly) and units without a step (float32 only)."""
        if not self.dtype.startswith("float"):
            return None
        return recording_steps(self.unit, self.shape[0]) if self.shape else recording_step(self.unit)

    def __post_init__(self):
        if not _NAME.match(self.name):
            raise ValueError(f"telemetry field name {self.name!r}: lower_snake_case wanted")
        if self.dtype not in _DTYPES:
            raise ValueError(f"telemetry field {self.name!r}: dtype {self.dtype!r} is not one of {', '.join(_DTYPES)}")
        if not (self.shape == () or (len(self.shape) == 1 and isinstance(self.shape[0], int) and self.shape[0] > 0)):
            raise ValueError(f"telemetry field {self.name!r}: shape {self.shape!r} is not () or (n,) with n > 0")


@dataclass(frozen=True)
class TelemetryChannel:
    """`on_change`: recorded only in the cycles where a value changed (see the module docstring)."""

    topic: str
    schema_name: str  # protobuf full name, "package.Name"
    fields: tuple[TelemetryField, ...]
    on_change: bool = False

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


_STRUCT_CODES = {"float64": "d", "float32": "f", "int64": "q", "int32": "i", "int16": "h", "int8": "b",
                 "uint32": "I", "uint16": "H", "uint8": "B", "bool": "?"}


def record_packer(dtype: np.dtype, names: tuple[str, ...]) -> tuple[struct.Struct, int]:
    """(packer, offset): a Struct whose `pack_into(record_bytes, offset, *values)` writes the fields `names` of a
    record of `dtype` (TelemetrySchema.record_dtype) as assigning each field would, a row as its components in
    order (but a float for an integer field, or one beyond a float32 field's range, raises where the assignment
    would convert it). The fields
    must follow each other in the record, as a channel's fields and consecutive channels do.
    One pack_into costs about what one field assignment does (each is a few hundred ns): a loop writing several
    scalar fields a cycle writes them with one."""
    fields = [dtype.fields[name] for name in names]
    offset = end = fields[0][1]
    codes = []
    for name, (sub, at) in zip(names, (f[:2] for f in fields)):
        base = sub.base
        if at != end or not base.isnative or base.name not in _STRUCT_CODES:
            raise ValueError(f"record_packer: field {name!r} ({sub}, at byte {at}) does not follow the one before "
                             f"(byte {end}) as a native {', '.join(_STRUCT_CODES)}")
        count = int(np.prod(sub.shape, dtype=int))
        codes.append(f"{count}{_STRUCT_CODES[base.name]}" if sub.shape else _STRUCT_CODES[base.name])
        end = at + sub.itemsize
    packer = struct.Struct("=" + "".join(codes))
    if packer.size != end - offset:  # "=": standard sizes, no padding, as numpy's packed record
        raise ValueError(f"record_packer: {names} take {end - offset} bytes, the packer {packer.size}")
    return packer, offset


def quantised(values: np.ndarray, step: float | tuple[float, ...] | None) -> np.ndarray:
    """`values` as the recording keeps them: float32, rounded to a multiple of `step` first (one per component of
    the last axis for a tuple; None: float32 rounding only). The error is at most step / 2 plus float32's rounding
    (2^-24 of the value); NaN and +-inf stay, a finite value beyond float32's range (3.4e38) becomes +-inf."""
    values = np.asarray(values, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        if step is not None:
            step = np.asarray(step, dtype=np.float64)
            values = np.rint(values / step) * step  # powers of two: the division and product are exact
        return values.astype(np.float32)
