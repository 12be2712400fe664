"""Salisbury's stiffness controller (16)-(17) with gravity, Coriolis and inertia compensation (Fig. 6).

  tau = J^T K_k J (q_d - q) + J^T D_k J (q_d' - q') + M(q) q_d'' + C(q, q') q' + g(q) + tau_f(q_d')

J is the 7x7 augmented Jacobian (rows: tool linear, tool angular, psi), K_k and D_k the diagonal task-space
stiffness and damping over x_E = [p, orientation, psi]. The tool rows are taken at the measured q, not at the
reference q_d: a wrench h on the tool loads the joints with J(q)^T h, so only J(q) makes the static stiffness
the environment meets K_k itself (J(q)^T h = J(q)^T K_k J(q) dq gives h = K_k J(q) dq), and J(q) q' is the
tool's actual twist, so D_k damps the task-space velocity error exactly. The psi row (the null space's soft
spring, which no wrench on the tool loads) SlavePipeline takes from configuration control's evaluation at the
previous q_d, a fraction of a milliradian away: its swivel gradient would cost the cycle a second pass. The products are evaluated as
J^T (K_k * (J e)), never forming K_j, which is the same torque for a quarter of the work. For small
displacements J (q_d - q) is the task-space displacement dx, so tau - (dynamics) = J^T K_k dx. tau_f is
the friction feedforward (friction.py) of the configured drives, scaled by friction_compensation.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from teleop.controllers.friction import FrictionFeedforward
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.slave_params import StiffnessControlParams


def joint_stiffness_matrix(jacobian_aug: np.ndarray, stiffness_task: np.ndarray) -> np.ndarray:
    """K_j = J^T K_k J (16) [N m/rad], shape (n, n); K_k given as its diagonal (n,)."""
    return jacobian_aug.T @ (stiffness_task[:, None] * jacobian_aug)


class StiffnessController:
    """Joint torques [N m] (n,) tracking (q_d, q_d', q_d'') with task-space stiffness. Real-time safe."""

    def __init__(self, params: StiffnessControlParams, model: RobotModel):
        self.model = model
        self.stiffness_task = np.array(params.stiffness)
        self.damping_task = np.array(params.damping)
        if self.stiffness_task.shape != (model.n,):
            raise ValueError(f"stiffness_control needs {model.n} entries, got {self.stiffness_task.shape}")
        self.friction = FrictionFeedforward(model.joints, params.friction_compensation)

    def torque(self, jacobian_aug, q, dq, q_d, dq_d, ddq_d) -> np.ndarray:
        """tau of the module docstring; jacobian_aug (n, n) at the measured q."""
        J = jacobian_aug
        elastic = J.T.dot(self.stiffness_task * J.dot(q_d - q) + self.damping_task * J.dot(dq_d - dq))
        dynamics = pin.rnea(self.model.model, self.model.data, q, dq, ddq_d)
        return elastic + dynamics + self.friction.torque(dq_d)
