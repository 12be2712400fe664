"""The operational-space inertia of a frame: the mass a force at that frame meets (Khatib).

    Lambda(q) = (J M(q)^-1 J^T)^-1          (6, 6), J the frame's 6 x n Jacobian (LOCAL_WORLD_ALIGNED:
                                             rows [linear, angular], world axes, at the frame's origin)

M(q) includes the drives' reflected rotor inertia (RobotModel sets it as Pinocchio's armature), as the slave's
inertia compensation and the simulated plant do. A diagonal entry Lambda[i, i] is the inertia along (or about)
world axis i with the frame's other five coordinates held, the redundant arm's null space left free: the
stiffness controller holds the other coordinates with their own K_k, and the low K_k of psi leaves the null
space compliant. Pure: the model's data is used as scratch space.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from teleop.controllers.robot_model import RobotModel


def operational_space_inertia(model: RobotModel, q: np.ndarray, role: str = "tool") -> np.ndarray:
    """Lambda (6, 6) of the frame configured for `role` at q [rad] (n,): [kg] linear block, [kg m^2] angular."""
    q = np.asarray(q, dtype=float)
    if q.shape != (model.n,):
        raise ValueError(f"q must have shape ({model.n},), got {q.shape}")
    m, data = model.model, model.data
    mass = pin.crba(m, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle only
    pin.computeJointJacobians(m, data, q)
    pin.updateFramePlacements(m, data)
    jac = pin.getFrameJacobian(m, data, model.frame_id(role), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return np.linalg.inv(jac @ np.linalg.solve(mass, jac.T))
