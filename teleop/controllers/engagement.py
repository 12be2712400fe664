"""Engagement (clutch) of the slave to the master: offsets captured so that engaging never makes a jump.

While engaged the slave's desired tool pose is
  p_d = p_s0 + s R_sm (p_m - p_m0),    Q_d = (Q_sm (Q_m Q_m0^-1) Q_sm^-1) Q_s0
with (p_m0, Q_m0) the master pose and (p_s0, Q_s0) the slave's held desired pose at the moment of engaging,
s the position scale and Q_sm the rotation of the master base in the slave base. At the engaging sample
p_d = p_s0 and Q_d = Q_s0 exactly. A scale change re-anchors at the current target, so it never jumps either.
While disengaged the slave holds its last desired pose.
"""

from __future__ import annotations

import numpy as np

from teleop.controllers import quaternion as quat
from teleop.controllers.slave_params import EngagementParams


class Clutch:
    """Maps master poses (master base frame) to slave desired tool poses (slave base frame)."""

    def __init__(self, params: EngagementParams):
        self.scale = params.position_scale
        self.quat_sm = quat.from_rotation_vector(np.array(params.rotation_slave_master))
        self.R_sm = quat.to_matrix(self.quat_sm)
        self._rotated = bool(np.any(np.array(params.rotation_slave_master) != 0.0))
        self.engaged = False
        self.p_hold = np.zeros(3)
        self.quat_hold = quat.IDENTITY.copy()
        self._p_m0 = np.zeros(3)
        self._quat_m0 = quat.IDENTITY.copy()
        self._p_s0 = np.zeros(3)
        self._quat_s0 = quat.IDENTITY.copy()
        self._anchor(self._p_m0, self._quat_m0)

    def hold(self, p_slave, quat_slave) -> None:
        """Disengage (if engaged) and hold this desired pose (e.g. the measured pose at start-up)."""
        self.engaged = False
        self.p_hold = np.array(p_slave, dtype=float)
        self.quat_hold = np.array(quat_slave, dtype=float)

    def _anchor(self, p_master, quat_master) -> None:
        self._p_m0 = np.array(p_master, dtype=float)
        self._quat_m0 = np.array(quat_master, dtype=float)
        self._p_s0 = self.p_hold.copy()
        self._quat_s0 = self.quat_hold.copy()
        # p_d = offset + (s R_sm) p_m and Q_d = Q_sm Q_m C, with the constant parts folded at the anchor
        self._sR = self.scale * self.R_sm
        self._offset = self._p_s0 - self._sR @ self._p_m0
        c = quat.multiply(quat.conjugate(self._quat_m0), quat.multiply(quat.conjugate(self.quat_sm), self._quat_s0))
        self._quat_right = c

    def set_scale(self, scale: float, p_master, quat_master) -> None:
        """Change the position scale without a jump: re-anchor at the current target."""
        if not scale > 0:
            raise ValueError(f"position scale must be > 0, got {scale}")
        self.scale = float(scale)
        if self.engaged:
            self._anchor(p_master, quat_master)

    def update(self, engage: bool, p_master, quat_master) -> tuple[np.ndarray, np.ndarray]:
        """Desired slave pose (p [m] (3,), Q (4,)) for this sample. Real-time safe."""
        if engage and not self.engaged:
            self._anchor(p_master, quat_master)
        self.engaged = bool(engage)
        if not engage:
            return self.p_hold, self.quat_hold
        p_d = self._offset + self._sR.dot(p_master)
        quat_d = quat.multiply(quat_master, self._quat_right)
        if self._rotated:
            quat_d = quat.multiply(self.quat_sm, quat_d)
        self.p_hold, self.quat_hold = p_d, quat_d
        return p_d, quat_d
