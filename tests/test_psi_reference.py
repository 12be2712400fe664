"""The slave's swivel target while psi is commanded: smooth (bounded velocity and acceleration), no jump at a
step, the short way round across +-pi, and a tracker's staircase smoothed into a continuous velocity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleop.controllers.psi_reference import PsiReference
from teleop.controllers.swivel import wrap_angle

DT = 0.001


def run(ref, commands):
    return np.array([ref.step(c) for c in commands])


def test_a_step_is_approached_within_the_rate_and_acceleration_limits_and_settles():
    ref = PsiReference(4.0, 1.5, 10.0, DT)
    ref.reset(0.2)
    x = run(ref, [0.2 + 0.8] * 3000)
    v = np.diff(np.concatenate(([0.2], x))) / DT
    assert np.max(np.abs(v)) <= 1.5 + 1e-12
    assert np.max(np.abs(np.diff(np.concatenate(([0.0], v))))) <= 10.0 * DT + 1e-9
    assert x[-1] == pytest.approx(1.0, abs=1e-6)
    assert x.max() - 1.0 < 0.01 * 0.8  # the limits leave an overshoot under 1 % of the step


def test_a_ramp_is_followed_with_the_lag_of_a_critically_damped_filter():
    bw, rate = 4.0, 0.5
    ref = PsiReference(bw, 1.5, 10.0, DT)
    ref.reset(0.0)
    t = np.arange(1, 4001) * DT
    x = run(ref, rate * t)
    lag = rate * t[-1] - x[-1]
    assert lag == pytest.approx(2 * rate / (2 * math.pi * bw), rel=0.02)


def test_crossing_pi_goes_the_short_way():
    ref = PsiReference(4.0, 1.5, 10.0, DT)
    ref.reset(3.0)
    x = run(ref, [-3.0] * 2000)  # 0.28 rad away across +-pi, not 6 rad the other way
    steps = np.array([wrap_angle(b - a) for a, b in zip(x, x[1:])])
    assert np.sum(np.abs(steps)) < 1.1 * (2 * math.pi - 6.0) and x[-1] == pytest.approx(-3.0, abs=1e-6)


def test_a_tracker_staircase_becomes_a_smooth_velocity():
    """A 250 Hz staircase of a 0.6 rad/s swing (the command moves every 4th cycle): the target's velocity
    ripple is a small fraction of the rate, where following the staircase itself would pulse at 4x it."""
    ref = PsiReference(4.0, 1.5, 10.0, DT)
    ref.reset(0.0)
    k = np.arange(4000)
    command = 0.6 * (k // 4) * 4 * DT
    x = run(ref, command)
    v = np.diff(x)[2000:] / DT
    assert np.ptp(v) < 0.01 * 0.6


@pytest.mark.parametrize("key, value", [("bandwidth_hz", 0.0), ("max_rate_rad_s", -1.0),
                                        ("max_acceleration_rad_s2", math.nan), ("bandwidth_hz", 200.0)])
def test_bad_parameters_name_the_key(key, value):
    args = {"bandwidth_hz": 4.0, "max_rate_rad_s": 1.5, "max_acceleration_rad_s2": 10.0, "dt_s": DT}
    args[key] = value
    with pytest.raises(ValueError, match=key):
        PsiReference(**args)
