"""Scripted and recorded motions of the operator's head, for the simulated HMD tracker.

A HeadMotion is a function of time: `orientation(t_s) -> (4,)` [w, x, y, z], head in the master's base
(x forward, z up; R = Rz(yaw) Ry(pitch) Rx(roll)). Scripts:
- "quick-turns": rest, then minimum-jerk turns of the head (60 deg in 0.25 s, peak 450 deg/s, as a person
  glancing aside) left, right, back to centre, and a nod (30 deg down and up), each followed by a hold (6 s);
- "look-around": a slow scan for 8 s (yaw +-60 deg at 0.25 Hz, pitch +-20 deg at 0.4 Hz, roll +-10 deg at
  0.3 Hz, faded in and out over 1 s), then the quick turns from 8.5 s (14.5 s in all);
- a CSV recording (`from_csv`): columns t_s, w, x, y, z (a header line allowed), linear interpolation between
  rows, renormalised; before the first row and after the last the end rows hold.
Pure: no clocks, no I/O past loading the CSV.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from teleop.controllers.camera_head import camera_quaternion
from teleop.errors import ConfigError

SCRIPTS = ("look-around", "quick-turns")


def _min_jerk(s: float) -> float:
    s = 0.0 if s < 0.0 else 1.0 if s > 1.0 else s
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def _scan(t_s: float) -> np.ndarray:
    fade = _min_jerk(t_s / 1.0) * _min_jerk(8.0 - t_s)  # at rest, looking ahead, at both ends
    w = 2.0 * math.pi
    return fade * np.radians([60.0 * math.sin(w * 0.25 * t_s), 20.0 * math.sin(w * 0.4 * t_s),
                              10.0 * math.sin(w * 0.3 * t_s)])


def _quick_turns(t_s: float) -> np.ndarray:
    # (start time [s], yaw step, pitch step [deg]), each over 0.25 s
    yaw = pitch = 0.0
    for start, dyaw, dpitch in ((0.5, 60.0, 0.0), (1.5, -120.0, 0.0), (2.5, 60.0, 0.0), (3.5, 0.0, 30.0),
                                (4.5, 0.0, -30.0)):
        s = _min_jerk((t_s - start) / 0.25)
        yaw += dyaw * s
        pitch += dpitch * s
    return np.radians([yaw, pitch, 0.0])


class HeadMotion:
    """A head motion: a script name or a recording (times [s] and quaternions (k, 4))."""

    def __init__(self, name: str, times_s: np.ndarray | None = None, quats: np.ndarray | None = None):
        if times_s is None and name not in SCRIPTS:
            raise ConfigError(f"head motion {name!r}: allowed {', '.join(SCRIPTS)} or a CSV file")
        self.name = name
        self._t = times_s
        self._q = quats

    @classmethod
    def from_csv(cls, path: Path | str) -> HeadMotion:
        """A recorded motion: rows t_s, w, x, y, z, times strictly increasing; ConfigError naming the row."""
        path = Path(path)
        rows = []
        try:
            with path.open(newline="") as f:
                for i, row in enumerate(csv.reader(f)):
                    if not row or (i == 0 and not _is_number(row[0])):
                        continue
                    if len(row) != 5:
                        raise ConfigError(f"{path}: row {i + 1}: {len(row)} columns, expected t_s, w, x, y, z")
                    try:
                        vals = [float(v) for v in row]
                    except ValueError:
                        raise ConfigError(f"{path}: row {i + 1}: {row!r} is not five numbers") from None
                    if not all(math.isfinite(v) for v in vals) or np.linalg.norm(vals[1:]) < 0.5:
                        raise ConfigError(f"{path}: row {i + 1}: {row!r}: expected finite values and a quaternion "
                                          "of norm ~1")
                    if rows and vals[0] <= rows[-1][0]:
                        raise ConfigError(f"{path}: row {i + 1}: t_s = {vals[0]} not after {rows[-1][0]}")
                    rows.append(vals)
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read the head recording: {exc}") from None
        except UnicodeDecodeError:
            raise ConfigError(f"{path}: not a text CSV (not UTF-8); expected rows t_s, w, x, y, z") from None
        if len(rows) < 2:
            raise ConfigError(f"{path}: {len(rows)} rows, a head recording needs at least 2")
        a = np.array(rows)
        q = a[:, 1:] / np.linalg.norm(a[:, 1:], axis=1, keepdims=True)
        for k in range(1, len(q)):  # one hemisphere, so interpolation takes the short way
            if q[k].dot(q[k - 1]) < 0.0:
                q[k] = -q[k]
        return cls(str(path), a[:, 0], q)

    @property
    def duration_s(self) -> float:
        if self._t is not None:
            return float(self._t[-1])
        return 14.5 if self.name == "look-around" else 6.0

    def angles(self, t_s: float) -> np.ndarray:
        """Scripted (yaw, pitch, roll) [rad] at t_s (scripts only)."""
        if self.name == "look-around":
            return _scan(t_s) + _quick_turns(t_s - 8.5)
        return _quick_turns(t_s)

    def orientation(self, t_s: float) -> np.ndarray:
        """The head's orientation (4,) [w, x, y, z] at t_s."""
        if self._t is None:
            return camera_quaternion(self.angles(t_s))
        t, q = self._t, self._q
        k = int(np.searchsorted(t, t_s))
        if k <= 0:
            return q[0].copy()
        if k >= len(t):
            return q[-1].copy()
        s = (t_s - t[k - 1]) / (t[k] - t[k - 1])
        v = (1.0 - s) * q[k - 1] + s * q[k]
        return v / np.linalg.norm(v)


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False
