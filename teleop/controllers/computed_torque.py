"""Joint position control of the master by computed torque on the Pinocchio model.

  tau = M(q) (q_r'' + K_d (q_r' - q') + K_p (q_r - q)) + C(q, q') q' + g(q) + tau_f(q_r'),
  K_p = w^2, K_d = 2 zeta w

One RNEA call evaluates the rigid-body part (RNEA(q, q', a) = M(q) a + C(q, q') q' + g(q)); tau_f is the
friction feedforward of the configured drives (friction.py), scaled by friction_compensation, with its
Coulomb term smoothed over friction_smoothing_rad_s.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from teleop.controllers.friction import FrictionFeedforward
from teleop.controllers.master_params import JointControlParams
from teleop.controllers.robot_model import RobotModel


class ComputedTorque:
    """Joint torques [N m] (n,) that make every joint error decay as a critically damped 2nd-order system."""

    def __init__(self, params: JointControlParams, model: RobotModel):
        self.model = model
        w = params.natural_frequency_rad_s
        self.kp = w * w
        self.kd = 2.0 * params.damping_ratio * w
        # the gains as arrays: an array times an array costs less than times a Python float
        self._kp_n, self._kd_n = np.full(model.n, self.kp), np.full(model.n, self.kd)
        self.friction = FrictionFeedforward(model.joints, params.friction_compensation,
                                            params.friction_smoothing_rad_s)

    def torque(self, q, dq, q_r, dq_r, ddq_r) -> np.ndarray:
        a = ddq_r + self._kd_n * (dq_r - dq) + self._kp_n * (q_r - q)
        return pin.rnea(self.model.model, self.model.data, q, dq, a) + self.friction.torque(dq_r)
