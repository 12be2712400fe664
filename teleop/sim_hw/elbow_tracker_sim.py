"""A simulated strap-on elbow tracker: the operator's arm (operator_arm) sampled at the tracker's own rate and
sent as the datagrams of teleop.drivers.elbow_tracker_codec, in the tracker's frame, with position noise.

`sample(t_ns, p_wrist_master)` returns the datagram due at t_ns (None between samples): the bytes a real
tracker sends, which the in-process simulation hands to the driver's receive() and the sim-hw process sends
over UDP. Deterministic for a seed.
"""

from __future__ import annotations

import math

import numpy as np

from teleop.drivers import elbow_tracker_codec as codec
from teleop.sim_hw.operator_arm import OperatorArm


class ElbowTrackerSim:
    """The tracker of one operator arm. rotation_master_tracker: the tracker frame in the master base (a rotation
    vector [rad], as the driver's config); rate_hz: samples per second; noise_m: std of each coordinate [m]."""

    def __init__(self, arm: OperatorArm, rotation_master_tracker=(0.0, 0.0, 0.0), rate_hz: float = 250.0,
                 noise_m: float = 0.0005, seed: int = 0):
        if not 1.0 <= rate_hz <= 10_000.0:
            raise ValueError(f"rate_hz = {rate_hz!r}: allowed 1 to 10000")
        if not noise_m >= 0.0:
            raise ValueError(f"noise_m = {noise_m!r}: allowed >= 0")
        self.arm = arm
        rv = np.asarray(rotation_master_tracker, dtype=float)
        angle = float(np.linalg.norm(rv))
        if angle < 1e-12:
            self._R_tracker_master = np.eye(3)
        else:
            k = rv / angle
            K = np.array(((0.0, -k[2], k[1]), (k[2], 0.0, -k[0]), (-k[1], k[0], 0.0)))
            self._R_tracker_master = (np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K).T
        self._interval_ns = int(round(1e9 / rate_hz))
        self._noise = float(noise_m)
        self._rng = np.random.default_rng(seed)
        self._next_ns = 0
        self.seq = 0

    def sample(self, t_ns: int, p_wrist_m) -> bytes | None:
        """The datagram taken at t_ns if one is due (the tracker's clock is t_ns), else None."""
        if t_ns < self._next_ns:
            return None
        self._next_ns += self._interval_ns
        if self._next_ns <= t_ns:  # far behind (a jump of t): resynchronise instead of a burst
            self._next_ns = t_ns + self._interval_ns
        points = np.array(self.arm.points(t_ns * 1e-9, tuple(p_wrist_m)))  # (3, 3) master base
        if self._noise:
            points = points + self._rng.normal(0.0, self._noise, size=(3, 3))
        s, e, w = (tuple(p) for p in (points @ self._R_tracker_master.T).tolist())
        self.seq = (self.seq + 1) & 0xFFFFFFFF
        return codec.pack(codec.ArmSample(self.seq, t_ns, codec.VALID_ALL, s, e, w))
