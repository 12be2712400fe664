"""Safety shaping: pure functions applied after every law, before anything reaches a driver.

A value outside its limit is clipped (and the clipped joints are reported as a bit mask for telemetry);
a value that cannot be made safe by clipping -- non-finite, or a measured state outside its hard limits --
is refused with UnsafeCommand naming the signal, the joint, the value and the limit. The caller then
commands its safe state instead. All functions are real-time safe (small fixed-size arrays, no I/O).
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers.robot_model import LimitVectors
from teleop.controllers.vector_ops import clip
from teleop.errors import UnsafeCommand


_POWERS_OF_TWO = 1 << np.arange(62, dtype=np.int64)


def _mask(flags: np.ndarray) -> int:
    """Bit i set where flags[i] is true. (np.count_nonzero is a direct C call; ndarray.any() is not.)"""
    if not np.count_nonzero(flags):
        return 0
    return int(flags.dot(_POWERS_OF_TWO[: flags.shape[0]]))


def require_finite(name: str, values: np.ndarray) -> np.ndarray:
    """values (n,) unchanged if every element is finite; otherwise UnsafeCommand naming the first bad index."""
    if math.isfinite(values.dot(values)):  # one C call; nan or inf anywhere makes the sum of squares non-finite
        return values
    finite = np.isfinite(values)
    if np.count_nonzero(finite) < finite.size:
        i = int(np.flatnonzero(~finite)[0])
        raise UnsafeCommand(f"{name}[{i}] = {values.flat[i]!r} is not finite")
    return values


def require_within(name: str, values: np.ndarray, lo: np.ndarray, hi: np.ndarray, tolerance: float = 0.0,
                   joint_names: tuple[str, ...] | None = None) -> np.ndarray:
    """values unchanged if finite and lo - tolerance <= values <= hi + tolerance, else UnsafeCommand (for
    measured state). NaN fails the comparison, so one pass checks both."""
    lo_t, hi_t = (lo - tolerance, hi + tolerance) if tolerance else (lo, hi)
    if np.count_nonzero(clip(values, lo_t, hi_t) - values):  # zero inside; NaN (nonzero) for NaN
        require_finite(name, values)
        inside = (values >= lo_t) & (values <= hi_t)
        i = int(np.flatnonzero(~inside)[0])
        who = joint_names[i] if joint_names else str(i)
        slack = f" (tolerance {tolerance:g})" if tolerance else ""
        raise UnsafeCommand(f"{name} of joint {who} = {values[i]:.6g} outside [{lo[i]:.6g}, {hi[i]:.6g}]{slack}")
    return values


def _clip_then_slew(value, previous, lo, hi, max_step) -> tuple[np.ndarray, int]:
    """Clip into [lo, hi], then to previous +- max_step: inside the limits the result stays inside; a
    previous value outside them comes back at the slew rate instead of jumping."""
    shaped = clip(clip(value, lo, hi), previous - max_step, previous + max_step)
    return shaped, _mask(shaped != value)


def limit_joint_reference(q_ref: np.ndarray, q_ref_prev: np.ndarray, dt: float,
                          limits: LimitVectors) -> tuple[np.ndarray, int]:
    """Joint position reference [rad] clipped into the position limits and rate limited by the velocity limit.

    Returns (q_ref_shaped, clipped_mask). A non-finite reference is refused.
    """
    require_finite("joint reference", q_ref)
    return _clip_then_slew(q_ref, q_ref_prev, limits.position_min_rad, limits.position_max_rad,
                           limits.velocity_rad_s * dt)


def limit_torque(tau: np.ndarray, tau_prev: np.ndarray, dt: float, limits: LimitVectors) -> tuple[np.ndarray, int]:
    """Joint torque [N m] clipped to +-torque limit and slew limited; returns (tau_shaped, clipped_mask)."""
    require_finite("joint torque", tau)
    return _clip_then_slew(tau, tau_prev, -limits.torque_nm, limits.torque_nm, limits.torque_rate_nm_per_s * dt)


def shape_torque(tau: np.ndarray, tau_prev: np.ndarray, dt: float,
                 limits: LimitVectors) -> tuple[np.ndarray, np.ndarray, int, int]:
    """limit_torque then torque_to_current in one pass: (tau [N m], current [A], tau_mask, current_mask)."""
    tau, tau_mask = limit_torque(tau, tau_prev, dt, limits)
    current = tau * limits.amp_per_torque_nm
    shaped = clip(current, -limits.current_a, limits.current_a)
    return tau, shaped, tau_mask, _mask(shaped != current)


def torque_to_current(tau: np.ndarray, limits: LimitVectors) -> tuple[np.ndarray, int]:
    """Motor current setpoints [A] for joint torques [N m] (i = tau / (N eta kt)), clipped to the current limit."""
    require_finite("joint torque", tau)
    current = tau / limits.torque_per_amp_nm
    shaped = clip(current, -limits.current_a, limits.current_a)
    return shaped, _mask(shaped != current)
