"""The joint velocity a side's core estimates from successive joint angles: a filtered backward difference.

Pure: angles and their times in, velocity out; the core owns one estimator per side (DESIGN.md section 2).
"""

from __future__ import annotations

import math

import numpy as np

# Default cut-off of the velocity estimate: above the 1 kHz loops' bandwidth of interest (<= 50 Hz), low enough
# to damp the count quantisation (one slave count per 1 ms cycle is ~0.01 rad/s of raw difference).
DEFAULT_VELOCITY_CUTOFF_HZ = 200.0


def velocity_filter_coefficient(cutoff_hz: float, period_s: float) -> float:
    """alpha = exp(-2 pi f_c T) of the first-order low-pass at cut-off f_c [Hz] sampled every T [s]."""
    if not (cutoff_hz > 0 and period_s > 0 and math.isfinite(cutoff_hz) and math.isfinite(period_s)):
        raise ValueError(f"need cutoff_hz > 0 and period_s > 0, got cutoff_hz={cutoff_hz}, period_s={period_s}")
    return math.exp(-2.0 * math.pi * cutoff_hz * period_s)


def filtered_velocity(v_prev: np.ndarray, q: np.ndarray, q_prev: np.ndarray, period_s: float, alpha: float) -> np.ndarray:
    """Velocity [rad/s] (n,): the backward difference (q - q_prev) / T through a first-order low-pass.

    v = alpha v_prev + (1 - alpha) (q - q_prev) / T, with alpha from velocity_filter_coefficient (exact
    discretisation of the low-pass for a difference held over the period). Pure: arrays in, array out.
    """
    return alpha * v_prev + ((1.0 - alpha) / period_s) * (q - q_prev)


class VelocityEstimator:
    """filtered_velocity with its state: decoded angles [rad] (n,) in, velocity [rad/s] out.

    period_s: the nominal sample period T [s]; cutoff_hz: the low-pass cut-off (DEFAULT_VELOCITY_CUTOFF_HZ =
    200 Hz: at 1 kHz it lags ~0.8 ms). `update` assumes one period between samples; `update_at` takes the
    sample's time [ns] and uses the real interval when it is not the period (a late cycle).
    """

    def __init__(self, q0: np.ndarray, period_s: float, cutoff_hz: float = DEFAULT_VELOCITY_CUTOFF_HZ,
                 t0_ns: int = 0):
        self.period_s = float(period_s)
        self.cutoff_hz = float(cutoff_hz)
        self.alpha = velocity_filter_coefficient(self.cutoff_hz, self.period_s)
        self._period_ns = round(self.period_s * 1e9)
        self._difference_gain = (1.0 - self.alpha) / self.period_s  # filtered_velocity's, for one period
        self.reset(q0, t0_ns)

    def reset(self, q: np.ndarray, t_ns: int = 0) -> None:
        """Start from angles q [rad] at rest, sampled at t_ns [ns]."""
        self.q_prev = np.array(q, dtype=float)
        self.v = np.zeros_like(self.q_prev)
        self.t_prev_ns = int(t_ns)
        # update_at's coefficients as arrays: an array times an array is cheaper than times a Python float
        self._alpha_n = np.full(self.q_prev.shape, self.alpha)
        self._difference_gain_n = np.full(self.q_prev.shape, self._difference_gain)

    def update(self, q: np.ndarray) -> np.ndarray:
        """Velocity [rad/s] (n,) after the angles q [rad] of the next sample, one period after the last: a fresh
        array each call (the estimator never writes into it), which the caller may keep."""
        self.v = filtered_velocity(self.v, q, self.q_prev, self.period_s, self.alpha)
        self.q_prev = np.array(q, dtype=float)
        self.t_prev_ns += self._period_ns
        return self.v

    def update_at(self, q: np.ndarray, t_ns: int) -> np.ndarray:
        """As update, for angles sampled at t_ns [ns]: a late sample is differenced over its real interval (the
        filter's coefficient for that interval); a sample no later than the last keeps the estimate."""
        dt_ns = t_ns - self.t_prev_ns
        if dt_ns == self._period_ns:  # update, inlined: the every-cycle case
            self.v = self._alpha_n * self.v + self._difference_gain_n * (q - self.q_prev)
            self.q_prev = np.array(q, dtype=float)
            self.t_prev_ns += self._period_ns
            return self.v
        if dt_ns <= 0:
            return self.v
        dt_s = dt_ns * 1e-9
        self.v = filtered_velocity(self.v, q, self.q_prev, dt_s, velocity_filter_coefficient(self.cutoff_hz, dt_s))
        self.q_prev = np.array(q, dtype=float)
        self.t_prev_ns = int(t_ns)
        return self.v
