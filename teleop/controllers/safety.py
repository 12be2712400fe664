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
from teleop.controllers.vector_ops import clip, count_nonzero
from teleop.errors import UnsafeCommand


_POWERS_OF_TWO = 1 << np.arange(62, dtype=np.int64)


def _mask(flags: np.ndarray) -> int:
    """Bit i set where flags[i] is true. (count_nonzero is a direct C call; ndarray.any() is not.)"""
    if not count_nonzero(flags):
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


def require_all_finite(names: tuple[str, ...], *arrays: np.ndarray) -> None:
    """require_finite of each array (1-D) with its name, by one finite sum of them all when all are finite (the
    usual case); otherwise UnsafeCommand naming the first bad signal and index."""
    total = 0.0
    for a in arrays:  # a nan or inf anywhere makes the sum not finite; sums of floats cost less than concatenate
        total += sum(a.tolist())
    if math.isfinite(total):
        return
    for name, a in zip(names, arrays):  # finite values whose sum overflows pass here
        require_finite(name, a)


def require_within(name: str, values: np.ndarray, lo: np.ndarray, hi: np.ndarray, tolerance: float = 0.0,
                   joint_names: tuple[str, ...] | None = None) -> np.ndarray:
    """values unchanged if finite and lo - tolerance <= values <= hi + tolerance, else UnsafeCommand (for
    measured state). NaN fails the comparison, so one pass checks both."""
    lo_t, hi_t = (lo - tolerance, hi + tolerance) if tolerance else (lo, hi)
    if count_nonzero(clip(values, lo_t, hi_t) - values):  # zero inside; NaN (nonzero) for NaN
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


class CycleShaping:
    """limit_joint_reference, shape_torque and the measured-position check for one robot at one fixed period,
    with the bounds they derive from LimitVectors and dt (negated limits, steps per period, tolerance bands)
    derived once at construction: the same results as those functions, for fewer array operations per cycle.
    Real-time safe; holds no state between calls."""

    def __init__(self, limits: LimitVectors, dt: float, position_tolerance_rad: float = 0.0,
                 joint_names: tuple[str, ...] | None = None):
        self.limits = limits
        self.dt = float(dt)
        self.position_tolerance_rad = float(position_tolerance_rad)
        self.joint_names = joint_names
        self._q_min, self._q_max = limits.position_min_rad, limits.position_max_rad
        self._q_lo, self._q_hi = self._q_min - self.position_tolerance_rad, self._q_max + self.position_tolerance_rad
        self._q_step = limits.velocity_rad_s * self.dt
        self._tau_max = limits.torque_nm
        self._tau_min = -limits.torque_nm
        self._tau_step = limits.torque_rate_nm_per_s * self.dt
        self._amp = limits.amp_per_torque_nm
        self._i_max = limits.current_a
        self._i_min = -limits.current_a

    def require_measured(self, name: str, q: np.ndarray) -> np.ndarray:
        """require_within(name, q, position limits, position_tolerance_rad, joint_names)."""
        if count_nonzero(clip(q, self._q_lo, self._q_hi) - q):  # zero inside; NaN (nonzero) for NaN
            require_within(name, q, self._q_min, self._q_max, self.position_tolerance_rad, self.joint_names)
        return q

    def require_following(self, q_ref: np.ndarray, q: np.ndarray, max_error_rad: float) -> None:
        """UnsafeCommand naming the joint, its error and the bound when a measured joint q is further than
        max_error_rad from its reference q_ref (a drive's following-error window); nothing otherwise."""
        error = q - q_ref
        if count_nonzero(clip(error, -max_error_rad, max_error_rad) - error):  # zero within the window
            i = int(np.argmax(np.abs(error)))
            name = self.joint_names[i] if self.joint_names else str(i)
            raise UnsafeCommand(f"joint {name} is {error[i]:+.4g} rad from its reference (q - q_d), beyond "
                                f"stiffness_control.max_joint_error_rad = {max_error_rad:g}: the arm does not follow")

    def joint_reference(self, q_ref: np.ndarray, q_ref_prev: np.ndarray) -> tuple[np.ndarray, int]:
        """limit_joint_reference(q_ref, q_ref_prev, dt, limits)."""
        require_finite("joint reference", q_ref)
        return _clip_then_slew_into(q_ref, q_ref_prev, self._q_min, self._q_max, self._q_step)

    def torque(self, tau: np.ndarray, tau_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
        """shape_torque(tau, tau_prev, dt, limits): (tau [N m], current [A], tau_mask, current_mask)."""
        require_finite("joint torque", tau)
        shaped, tau_mask = _clip_then_slew_into(tau, tau_prev, self._tau_min, self._tau_max, self._tau_step)
        current = shaped * self._amp
        limited = clip(current, self._i_min, self._i_max)
        return shaped, limited, tau_mask, _mask(limited != current)


def _clip_then_slew_into(value, previous, lo, hi, max_step) -> tuple[np.ndarray, int]:
    """_clip_then_slew, the second clip written into the first's fresh result."""
    shaped = clip(value, lo, hi)
    clip(shaped, previous - max_step, previous + max_step, out=shaped)
    return shaped, _mask(shaped != value)
