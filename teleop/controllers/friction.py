"""Friction feedforward from the drives' configured friction (the paper's H includes friction, Fig. 6).

  tau_f = b q_d' + F_c tanh(q_d' / v_s)

with the desired velocity q_d' rather than the measured one: it anticipates the friction the motion will
meet without feeding encoder noise through the sign function, and v_s smooths the reversal.
"""

from __future__ import annotations

import numpy as np

from teleop.controllers.robot_spec import JointSpec

SMOOTHING_VELOCITY_RAD_S = 0.01


class FrictionFeedforward:
    """Joint torques [N m] (n,) that cancel the modelled Coulomb + viscous friction at the desired velocity."""

    def __init__(self, joints: tuple[JointSpec, ...], fraction: float = 1.0,
                 smoothing_rad_s: float = SMOOTHING_VELOCITY_RAD_S):
        if not 0.0 <= fraction <= 1.0 or not smoothing_rad_s > 0:
            raise ValueError(f"need 0 <= fraction <= 1 and smoothing > 0, got {fraction}, {smoothing_rad_s}")
        self.coulomb = fraction * np.array([j.coulomb_friction_nm for j in joints])
        self.viscous = fraction * np.array([j.viscous_friction_nm_s_per_rad for j in joints])
        self.inv_smoothing = 1.0 / smoothing_rad_s
        self._inv_smoothing_n = np.full(self.coulomb.shape, self.inv_smoothing)  # array times array: cheaper

    def torque(self, dq_d: np.ndarray) -> np.ndarray:
        return self.viscous * dq_d + self.coulomb * np.tanh(dq_d * self._inv_smoothing_n)
