"""Can the slave's stiffness controller run this arm at its loop period? Checked once at load, at the home pose.

The joint damping of Salisbury's controller, D_j = J^T D_k J (17), acts through a velocity sampled once per
period T and held: along a joint direction of inertia m it is stable only while d T / m < 2 (each step would
overshoot the velocity's zero beyond that), less with the velocity filter's lag. The worst direction is the
largest generalised eigenvalue of (D_j, M(q)), so the check computes lambda_max(M^-1 D_j) T. An arm whose
distal joints carry almost no inertia (a URDF without the drives' reflected rotor inertia N^2 J_rotor) fails
it with the default gains. Measured in the lockstep simulation on tests/models/iiwa_like7 (no rotor inertia):
stable at 1.39, diverging within 0.6 s at 2.32 and 4.65; the shipped arm has 0.29. DAMPING_STEP_LIMIT keeps a
margin of 2 below the bound for the pose dependence of M and the filter.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

DAMPING_STEP_LIMIT = 1.0


def damping_step(model: pin.Model, q: np.ndarray, jacobian: np.ndarray, damping_diagonal, period_s: float):
    """(lambda_max(M^-1 J^T D_k J) T, index of the joint that dominates that direction) at q."""
    data = model.createData()
    M = pin.crba(model, data, np.asarray(q, dtype=float))
    M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
    D = jacobian.T @ np.diag(np.asarray(damping_diagonal, dtype=float)) @ jacobian
    L_inv = np.linalg.inv(np.linalg.cholesky(M))
    values, vectors = np.linalg.eigh(L_inv @ D @ L_inv.T)
    direction = L_inv.T @ vectors[:, -1]  # the joint-space direction of the largest eigenvalue
    return float(values[-1] * period_s), int(np.argmax(np.abs(direction)))


def damping_step_warning(model: pin.Model, q: np.ndarray, jacobian: np.ndarray, damping_diagonal,
                         period_s: float, joint_names: tuple[str, ...]) -> str | None:
    """One line when the damping is too large for the arm's inertia at this period, else None."""
    step, joint = damping_step(model, q, jacobian, damping_diagonal, period_s)
    if step <= DAMPING_STEP_LIMIT:
        return None
    return (f"stiffness_control.damping gives D T / M = {step:.3g} at the home pose, mostly joint "
            f"{joint_names[joint]} (needs <= {DAMPING_STEP_LIMIT:g}; above 2 the sampled damping diverges): its "
            "inertia is too small for these gains at this period; give the drives' rotor_inertia_kg_m2 or lower "
            "stiffness_control.damping")


def safe_state_damping_warning(model: pin.Model, q: np.ndarray, damping_n_m_s_per_rad, period_s: float,
                               joint_names: tuple[str, ...]) -> str | None:
    """The same check for the safe state's joint damping D (teleop/controllers/safe_state.py; a number, or one per
    joint as hold_damping gives it at q): one line when lambda_max(M^-1 D) T is above DAMPING_STEP_LIMIT at q,
    else None."""
    n = len(joint_names)
    diagonal = np.broadcast_to(np.asarray(damping_n_m_s_per_rad, dtype=float), (n,))
    step, joint = damping_step(model, q, np.eye(n), diagonal, period_s)
    if step <= DAMPING_STEP_LIMIT:
        return None
    return (f"safe_state.damping_n_m_s_per_rad gives D T / M = {step:.3g} at the home pose, mostly joint "
            f"{joint_names[joint]} (needs <= {DAMPING_STEP_LIMIT:g}; above 2 the sampled damping diverges): the "
            "safe state would shake that joint; give the drives' rotor_inertia_kg_m2 or lower the damping")
