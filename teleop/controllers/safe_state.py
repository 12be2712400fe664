"""The two sides' safe states (DESIGN.md section 8), as pure torque laws and their configured gains.

- Slave: hold the joint positions measured when the safe state began, with gravity compensation and high
  damping: tau = g(q) + K (q_hold - q) - D q'. An arm is never dropped; amplifiers go off only where every
  joint has a brake (JointSpec.has_brake), as the HAL switches a side's amplifiers together.
- Master: display no force and hold the handle with high damping: tau = g(q) - D q'. The operator can always
  move the handle and let go; it does not fall.
Both outputs pass the same torque shaping as the pipelines' (limits, slew from the last torque, currents).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.schema import spec


@dataclass(frozen=True, kw_only=True)
class SlaveSafeStateParams:
    """The slave's hold in FAULT, STOPPING and before power (per joint, joint side)."""

    stiffness_n_m_per_rad: float = spec(300.0, ge=0, doc="joint stiffness toward the pose held [N m/rad]")
    damping_n_m_s_per_rad: float = spec(20.0, ge=0, doc="joint damping [N m s/rad]")


@dataclass(frozen=True, kw_only=True)
class MasterSafeStateParams:
    """The master's damper in FAULT, STOPPING and before power (per joint, joint side)."""

    damping_n_m_s_per_rad: float = spec(8.0, ge=0, doc="joint damping the operator feels on the handle [N m s/rad]")


def hold_torque(gravity_nm: np.ndarray, q: np.ndarray, dq: np.ndarray, q_hold: np.ndarray,
                stiffness_n_m_per_rad: float, damping_n_m_s_per_rad: float) -> np.ndarray:
    """tau [N m] (n,) = g(q) + K (q_hold - q) - D q' (the slave's hold; K = 0 is the master's damper)."""
    return gravity_nm + stiffness_n_m_per_rad * (q_hold - q) - damping_n_m_s_per_rad * dq
