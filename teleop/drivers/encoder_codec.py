"""Joint encoder counts <-> joint angle.

One codec for the simulated encoder (which produces counts) and the driver (which decodes them), so both
quantise and wrap alike.

- Counts per joint revolution = encoder_counts_per_motor_rev * gear_ratio (4096 N for the MR encoders on the
  motor shaft): one count is 2 pi / (4096 N) [rad] of joint angle.
- A reading is the nearest count to the angle, plus a per-joint offset [counts] (the reading at q = 0), in a
  signed 32-bit counter that wraps: raw = wrap_int32(floor(q / resolution + 1/2) + offset). Hence
  encode(decode(c)) == c and |decode(encode(q)) - q| <= resolution / 2.
- Multi-turn unwrapping: successive readings are joined by the shortest step modulo 2^32, which is right as long
  as a joint moves less than 2^31 counts between two readings (for N = 160 that is 3276 joint revolutions).
  The first reading is taken as the one within 2^31 counts of the offset, i.e. of the calibrated zero.

The joint velocity estimated from successive angles is the cores' (teleop/controllers/velocity_estimate.py).

Real-time safe after construction: a few numpy operations on arrays of shape (n,), no allocation but the
results'.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from teleop.controllers.robot_spec import JointSpec

_HALF_RANGE = 1 << 31
_MASK_32 = (1 << 32) - 1

def wrap_int32(counts):
    """Counts modulo 2^32 as a signed 32-bit value in [-2^31, 2^31): Python int, or int64 ndarray for an array."""
    if isinstance(counts, (int, np.integer)):
        return ((int(counts) + _HALF_RANGE) & _MASK_32) - _HALF_RANGE
    c = np.asarray(counts, dtype=np.int64)
    return ((c + _HALF_RANGE) & _MASK_32) - _HALF_RANGE


def counts_per_joint_rev(joint: JointSpec) -> float:
    """Encoder counts per joint revolution, encoder_counts_per_motor_rev * gear_ratio (need not be an integer)."""
    return float(joint.encoder_counts_per_motor_rev) * float(joint.gear_ratio)


class EncoderCodec:
    """Angles [rad] <-> 32-bit encoder readings [counts] of n joints.

    counts_per_rev: counts per joint revolution, shape (n,), each > 0.
    offset_counts: the reading at q = 0 for each joint, shape (n,), integers (default 0).
    """

    def __init__(self, counts_per_rev: Sequence[float], offset_counts: Sequence[int] | None = None):
        cpr = np.array(counts_per_rev, dtype=float).reshape(-1)
        # no joint at all is allowed: the JR3 read alone (teleop diag jr3) has a hardware without joints
        if not np.all(np.isfinite(cpr)) or not np.all(cpr > 0):
            raise ValueError(f"counts_per_rev must be finite and > 0 for every joint, got {cpr.tolist()}")
        n = cpr.size
        if offset_counts is None:
            offset = np.zeros(n, dtype=np.int64)
        else:
            values = list(np.asarray(offset_counts).reshape(-1))
            if len(values) != n or not all(isinstance(v, (int, np.integer)) for v in values):
                raise ValueError(f"offset_counts must be {n} integers, got {list(offset_counts)!r}")
            offset = np.array([int(v) for v in values], dtype=np.int64)
        self.n = n
        self.counts_per_rev = cpr
        self.resolution_rad = 2.0 * math.pi / cpr  # one count of joint angle, (n,)
        self.offset_counts = offset
        self._counts_per_rad = cpr / (2.0 * math.pi)
        self._offset_plus_half = offset + 0.5
        for a in (self.counts_per_rev, self.resolution_rad, self.offset_counts, self._counts_per_rad,
                  self._offset_plus_half):
            a.setflags(write=False)

    @classmethod
    def from_joints(cls, joints: Sequence[JointSpec], offset_counts: Sequence[int] | None = None) -> EncoderCodec:
        """Codec for the configured joints: 4096 N counts per joint revolution each (their encoder_counts_per_motor_rev)."""
        return cls([counts_per_joint_rev(j) for j in joints], offset_counts)

    def encode(self, q_rad: np.ndarray) -> np.ndarray:
        """Raw readings of joint angles q [rad], shape (n,) -> int32 ndarray (n,), wrapped at 32 bits.

        floor(q cpr + offset + 0.5): the offset is an integer, so adding it before the floor is exact while the
        count stays below 2^52 (a billion turns of any of these encoders)."""
        x = np.multiply(q_rad, self._counts_per_rad)
        x += self._offset_plus_half
        np.floor(x, out=x)
        return x.astype(np.int64).astype(np.int32)  # the integer cast keeps the low 32 bits: the two's complement wrap

    def first_unwrapped(self, raw_counts) -> np.ndarray:
        """Unwrapped counts (int64, (n,)) of a first reading: the value within 2^31 counts of each joint's offset."""
        raw = np.asarray(raw_counts, dtype=np.int64)
        return self.offset_counts + wrap_int32(raw - self.offset_counts)

    @staticmethod
    def unwrap(previous_unwrapped: np.ndarray, raw_counts) -> np.ndarray:
        """Unwrapped counts (int64, (n,)) after a new raw reading: the previous value plus the shortest step mod 2^32."""
        prev = np.asarray(previous_unwrapped, dtype=np.int64)
        return prev + wrap_int32(np.asarray(raw_counts, dtype=np.int64) - prev)

    def decode(self, unwrapped_counts: np.ndarray) -> np.ndarray:
        """Joint angles [rad], shape (n,), of unwrapped counts (the offset removed)."""
        return (np.asarray(unwrapped_counts, dtype=np.int64) - self.offset_counts) * self.resolution_rad


class MultiTurnDecoder:
    """Successive raw readings of n encoders -> continuous joint angles [rad], with multi-turn unwrapping.

    Explicit state: the unwrapped counts of the last reading and that raw reading. Each step is the difference
    of two readings in int32 arithmetic, which wraps exactly as the counters do: the shortest step mod 2^32, as
    EncoderCodec.unwrap computes it (a joint must move less than 2^31 counts between two readings).
    `reset(raw)` takes a first reading.
    """

    def __init__(self, codec: EncoderCodec, first_raw_counts):
        self.codec = codec
        self.reset(first_raw_counts)

    @property
    def unwrapped(self) -> np.ndarray:
        """Unwrapped counts (int64, (n,)) of the last reading."""
        return self._from_offset + self.codec.offset_counts

    def reset(self, first_raw_counts) -> np.ndarray:
        """Start again from a first reading; returns its angles [rad] (n,)."""
        unwrapped = self.codec.first_unwrapped(first_raw_counts)
        self._last_raw = np.asarray(first_raw_counts).astype(np.int32)
        self._from_offset = unwrapped - self.codec.offset_counts  # int64: counts from each joint's zero
        return self._from_offset * self.codec.resolution_rad

    def update(self, raw_counts) -> np.ndarray:
        """Angles [rad] (n,) of the next reading (raw int32 counts, shape (n,))."""
        raw = np.asarray(raw_counts, dtype=np.int32)
        step = raw - self._last_raw  # int32 arrays wrap modulo 2^32 into [-2^31, 2^31), silently
        self._last_raw = raw
        self._from_offset = self._from_offset + step
        return self._from_offset * self.codec.resolution_rad
