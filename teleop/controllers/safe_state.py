"""The two sides' safe states (DESIGN.md section 8), as pure torque laws and their configured gains.

- Slave: hold the joint positions measured when the safe state began, with gravity compensation and high
  damping: tau = g(q) + K (q_hold - q) - D q'. An arm is never dropped; amplifiers go off only where every
  joint has a brake (JointSpec.has_brake), as the HAL switches a side's amplifiers together.
- Master: display no force and hold the handle with high damping: tau = g(q) - D q'. The operator can always
  move the handle and let go; it does not fall.
D is diagonal, per joint, set from the arm's inertia where the safe state begins (hold_damping). One damping for
every joint held a heavy joint underdamped: under the 8 N m s/rad that suits the slave's wrist, its shoulder
(M_ii 2.3 kg m^2 at the home pose) had zeta 0.15 and, faulted while turning at 1 rad/s, swung back through the
pose held by 61 % of its excursion, crossing it six times (tests/test_safe_state_damping.py); with zeta 1 it
stops at a 31 mrad excursion without swinging back. The master's first joint, which turns the whole device
(M_ii up to 5.5 kg m^2 in its workspace), coasted with a time constant of 0.7 s; M_ii / tau gives it tau.
Both outputs pass the same torque shaping as the pipelines' (limits, slew from the last torque, currents).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.schema import spec


# the inertia-derived damping at most this lambda_max(M^-1 D) T: half the bound of the damping check
# (teleop.controllers.gain_checks.DAMPING_STEP_LIMIT; above 2 the sampled damping diverges)
INERTIA_DAMPING_STEP_LIMIT = 0.5


@dataclass(frozen=True, kw_only=True)
class SlaveSafeStateParams:
    """The slave's hold in FAULT, STOPPING and before power (per joint, joint side)."""

    stiffness_n_m_per_rad: float = spec(300.0, ge=0, doc="joint stiffness toward the pose held [N m/rad]")
    damping_n_m_s_per_rad: float = spec(
        8.0, ge=0, doc="every joint's damping at least this [N m s/rad] (a warning when the lightest joint "
                       "cannot take it at the period)")
    damping_ratio: float = spec(
        1.0, ge=0, le=10, doc="and at least 2 zeta sqrt(K M_ii) at the pose held: zeta 1 holds every joint "
                              "critically damped whatever its inertia (0: the floor above alone)")


@dataclass(frozen=True, kw_only=True)
class MasterSafeStateParams:
    """The master's damper in FAULT, STOPPING and before power (per joint, joint side)."""

    damping_n_m_s_per_rad: float = spec(
        8.0, ge=0, doc="every joint's damping at least this [N m s/rad], what the operator feels on the handle")
    damping_time_constant_s: float = spec(
        0.2, ge=0, le=10, doc="and at least M_ii / tau at the pose where the safe state began: a joint let go "
                              "in motion slows by e within about tau [s] however heavy (0: the floor alone)")


def hold_damping(mass_matrix: np.ndarray, period_s: float, damping_floor: float, stiffness: float = 0.0,
                 damping_ratio: float = 0.0, time_constant_s: float = 0.0) -> np.ndarray:
    """D [N m s/rad] (n,) per joint: the largest of damping_floor, 2 damping_ratio sqrt(stiffness M_ii) and
    M_ii / time_constant_s (each term 0 where its gain is). The inertia terms together are scaled down, where
    needed, to lambda_max(M^-1 D) T <= INERTIA_DAMPING_STEP_LIMIT: with the joints coupled, D_i / M_ii alone does
    not bound what one period can sample. mass_matrix: M (n, n) [kg m^2] (rotor inertia included; the upper
    triangle is read) at the pose the safe state holds."""
    M = np.triu(mass_matrix) + np.triu(mass_matrix, 1).T
    m = np.diag(M)
    inertial = np.zeros_like(m)
    if damping_ratio > 0 and stiffness > 0:
        inertial = 2.0 * damping_ratio * np.sqrt(stiffness * m)
    if time_constant_s > 0:
        inertial = np.maximum(inertial, m / time_constant_s)
    if inertial.any():
        L_inv = np.linalg.inv(np.linalg.cholesky(M))
        step = float(np.linalg.eigvalsh((L_inv * inertial) @ L_inv.T)[-1]) * period_s  # L^-1 D L^-T
        if step > INERTIA_DAMPING_STEP_LIMIT:
            inertial *= INERTIA_DAMPING_STEP_LIMIT / step
    return np.maximum(inertial, float(damping_floor))


def hold_torque(gravity_nm: np.ndarray, q: np.ndarray, dq: np.ndarray, q_hold: np.ndarray,
                stiffness_n_m_per_rad: float, damping_n_m_s_per_rad) -> np.ndarray:
    """tau [N m] (n,) = g(q) + K (q_hold - q) - D q' (the slave's hold; K = 0 is the master's damper); D a
    number or one per joint (hold_damping)."""
    return gravity_nm + stiffness_n_m_per_rad * (q_hold - q) - damping_n_m_s_per_rad * dq
