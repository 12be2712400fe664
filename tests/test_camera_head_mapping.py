"""The head-to-camera mapping: ZYX angles, the rate-limited trajectory and the camera-head core, as properties
over seeded random head motions (the trajectory never leaves its limits, never exceeds its velocity or its
acceleration, stops on a still target; engaging, losing the head and disabling never make a jump)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.camera_head import (AxisTrajectory, CameraHeadLimits, camera_quaternion, head_angles,
                                            pointing_error_rad)
from teleop.controllers.camera_head_core import CameraHeadCore
from teleop.errors import ConfigError
from teleop.schema import build

DT = 1e-3
PERIOD_NS = 1_000_000
LIMITS = CameraHeadLimits()
LO, HI, VMAX, AMAX = LIMITS.arrays_rad()
TOL = 1e-9


def _random_angles(rng, n):
    return np.column_stack([rng.uniform(-math.pi, math.pi, n), rng.uniform(-1.5, 1.5, n),
                            rng.uniform(-math.pi, math.pi, n)])


@pytest.mark.parametrize("seed", range(3))
def test_head_angles_invert_the_camera_orientation(seed):
    for a in _random_angles(np.random.default_rng(seed), 200):
        q = camera_quaternion(a)
        assert abs(np.linalg.norm(q) - 1.0) < 1e-12
        np.testing.assert_allclose(head_angles(q, a[0]), a, atol=1e-9)
        np.testing.assert_allclose(head_angles(-q, a[0]), a, atol=1e-9)  # either sign of one orientation
        assert pointing_error_rad(q, a) < 1e-6


def test_camera_orientation_is_pan_then_tilt_then_roll():
    pan, tilt, roll = 0.4, -0.3, 0.2
    expected = quat.multiply(quat.multiply(quat.from_rotation_vector(np.array([0, 0, pan])),
                                           quat.from_rotation_vector(np.array([0, tilt, 0]))),
                             quat.from_rotation_vector(np.array([roll, 0, 0])))
    np.testing.assert_allclose(camera_quaternion(np.array([pan, tilt, roll])), expected, atol=1e-12)


def test_yaw_is_taken_on_the_branch_nearest_the_current_pan():
    q = camera_quaternion(np.array([math.radians(179.0), 0.0, 0.0]))
    assert head_angles(q, math.radians(-178.0))[0] == pytest.approx(math.radians(179.0 - 360.0))
    assert head_angles(q, math.radians(170.0))[0] == pytest.approx(math.radians(179.0))


def test_pointing_error_is_the_rotation_between_head_and_cameras():
    a = np.array([0.3, 0.2, -0.1])
    q_head = quat.multiply(camera_quaternion(a), quat.from_rotation_vector(np.array([0.0, 0.0, 0.25])))
    assert pointing_error_rad(q_head, a) == pytest.approx(0.25, abs=1e-9)


def _run(traj, targets, velocities=None):
    ps, vs = [], []
    for k, t in enumerate(targets):
        ps.append(traj.step(t, DT, None if velocities is None else velocities[k]).copy())
        vs.append(traj.velocity_rad_s.copy())
    return np.array(ps), np.array(vs)


def _random_target_sequence(rng, n):
    """Targets that jump, wander, go far beyond the limits and vanish (None), held for random spans."""
    out, k = [], 0
    while k < n:
        span = int(rng.integers(1, 400))
        kind = rng.integers(0, 4)
        if kind == 0:
            out += [None] * span
        else:
            scale = 2.5 if kind == 1 else 1.0
            out += [rng.uniform(LO * scale, HI * scale)] * span
        k += span
    return out[:n]


@pytest.mark.parametrize("seed", range(6))
def test_trajectory_keeps_its_limits_for_any_targets(seed):
    rng = np.random.default_rng(seed)
    traj = AxisTrajectory(LIMITS)
    traj.reset(rng.uniform(LO, HI))
    targets = _random_target_sequence(rng, 4000)
    p, v = _run(traj, targets, [rng.uniform(-2 * VMAX, 2 * VMAX) if rng.random() < 0.3 else None for _ in targets])
    assert np.all(p >= LO - TOL) and np.all(p <= HI + TOL)
    assert np.all(np.abs(v) <= VMAX + TOL)
    dv = np.abs(np.diff(v, axis=0))
    assert np.all(dv <= AMAX * DT * (1 + 1e-9) + TOL)  # no jump in velocity: the acceleration limit holds
    # the position follows the velocity (trapezoid; the landing step on a target or a limit within a dt^2 / 2 of
    # it): no jump in position either
    assert np.all(np.abs(np.diff(p, axis=0) - 0.5 * (v[1:] + v[:-1]) * DT) <= 0.5 * AMAX * DT * DT + 1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_trajectory_stops_on_a_still_target_without_overshoot(seed):
    rng = np.random.default_rng(seed)
    traj = AxisTrajectory(LIMITS)
    start = rng.uniform(LO, HI)
    traj.reset(start)
    goal = rng.uniform(LO * 1.5, HI * 1.5)  # beyond a limit: it stops at the limit
    p, v = _run(traj, [goal] * 3000)
    reached = np.clip(goal, LO, HI)
    np.testing.assert_allclose(p[-1], reached, atol=1e-9)
    assert np.all(np.abs(v[-1]) < 1e-9)
    # monotonic from start to goal, within one step's a dt^2 of rounding
    overshoot = np.sign(reached - start) * (p - reached)
    assert np.all(overshoot <= AMAX * DT * DT)


def test_without_a_target_it_comes_to_rest_at_the_acceleration_limit():
    traj = AxisTrajectory(LIMITS)
    traj.reset(np.zeros(3))
    _run(traj, [HI] * 100)  # moving fast
    v0 = traj.velocity_rad_s.copy()
    assert np.all(np.abs(v0) > 0.25 * VMAX)
    p, v = _run(traj, [None] * 400)
    stop_cycles = int(np.ceil(np.max(np.abs(v0) / (AMAX * DT)))) + 1
    assert np.all(v[stop_cycles:] == 0.0)


def test_a_head_beyond_a_limit_at_engage_comes_back_without_a_jump():
    traj = AxisTrajectory(LIMITS)
    beyond = HI + np.radians([5.0, 5.0, 5.0])
    traj.reset(beyond)
    p, v = _run(traj, [np.zeros(3)] * 2000)
    assert np.all(np.abs(p[0] - beyond) <= AMAX * DT * DT)
    np.testing.assert_allclose(p[-1], 0.0, atol=1e-9)


def test_a_moving_target_is_followed_without_the_braking_lag():
    traj = AxisTrajectory(LIMITS)
    traj.reset(np.zeros(3))
    w = np.radians([100.0, 50.0, 30.0])  # [rad/s]
    t = np.arange(800) * DT
    targets = [w * tk for tk in t]
    p, _ = _run(traj, targets, [w] * len(t))
    lag = np.abs(np.array(targets[-1]) - p[-1])
    assert np.all(lag < 1e-6)  # the braking law alone would lag by w^2 / (2 a): 0.8 deg on pan
    assert np.all(w * w / (2 * AMAX) > 1e-3)


def test_limits_config_names_the_key():
    with pytest.raises(ConfigError, match="lower_deg"):
        build(CameraHeadLimits, {"lower_deg": [10.0, -60.0, -30.0], "upper_deg": [0.0, 60.0, 30.0]}, "x.toml")
    with pytest.raises(ConfigError, match="velocity_deg_s"):
        build(CameraHeadLimits, {"velocity_deg_s": [0.0, 1.0, 1.0]}, "x.toml")


# --- the core -----------------------------------------------------------------------------------------------


def _head_motion(rng, n):
    """A random smooth head motion (sum of sines) sampled at 90 Hz and held, as the tracker delivers it."""
    t = np.arange(n) * DT
    freqs = rng.uniform(0.1, 1.5, (3, 3))
    amps = np.radians(rng.uniform(0, [[80], [40], [25]], (3, 3)))
    angles = np.stack([np.sum(amps[i][:, None] * np.sin(2 * np.pi * freqs[i][:, None] * t), axis=0)
                       for i in range(3)], axis=1)
    held = angles[(np.floor(t * 90.0) / 90.0 / DT).astype(int)]
    return [camera_quaternion(a) for a in held]


@pytest.mark.parametrize("seed", range(4))
def test_core_never_jumps_at_engage_loss_of_head_or_disable(seed):
    rng = np.random.default_rng(seed)
    core = CameraHeadCore(LIMITS, PERIOD_NS)
    n = 3000
    heads = _head_motion(rng, n)
    measured = rng.uniform(LO, HI)  # the camera head is parked anywhere
    engaged = rng.random(n) < 0.999  # flickering engage, head lost now and then, drives off for a while
    engaged[:200] = False
    head_known = rng.random(n) < 0.995
    enabled = np.ones(n, dtype=bool)
    enabled[:50] = False
    enabled[1500:1520] = False
    targets, vels = [], []
    for k in range(n):
        out = core.step(k * PERIOD_NS, measured, bool(enabled[k]), heads[k] if head_known[k] else None,
                        bool(engaged[k]))
        if not enabled[k]:
            np.testing.assert_array_equal(out.target_rad, measured)  # a drive enables where it stands
            assert not out.following
        targets.append(out.target_rad.copy())
        vels.append(out.velocity_rad_s.copy())
        measured = out.target_rad.copy() if enabled[k] else measured  # an ideal head
    p, v = np.array(targets), np.array(vels)
    assert np.all(p >= np.minimum(LO, p[0]) - TOL) and np.all(p <= np.maximum(HI, p[0]) + TOL)
    assert np.all(np.abs(v) <= VMAX + TOL)
    on = enabled[1:] & enabled[:-1]
    assert np.all(np.abs(np.diff(v, axis=0))[on] <= AMAX * DT * (1 + 1e-9) + TOL)
    assert np.all(np.abs(np.diff(p, axis=0))[on] <= VMAX * DT + TOL)


def test_core_follows_the_head_and_reports_its_pointing_error():
    core = CameraHeadCore(LIMITS, PERIOD_NS)
    head = camera_quaternion(np.radians([30.0, -10.0, 5.0]))
    measured = np.zeros(3)
    out = core.step(0, measured, True, head, True)
    assert out.following
    assert out.error_deg == pytest.approx(math.degrees(pointing_error_rad(head, measured)))
    for k in range(1, 1000):
        out = core.step(k * PERIOD_NS, out.target_rad.copy(), True, head, True)
    np.testing.assert_allclose(out.target_rad, np.radians([30.0, -10.0, 5.0]), atol=1e-9)
    assert out.error_deg < 1e-6


def test_core_ignores_a_non_finite_head_and_reports_no_error_without_a_head():
    core = CameraHeadCore(LIMITS, PERIOD_NS)
    for k in range(100):
        out = core.step(k * PERIOD_NS, np.zeros(3), True, np.array([np.nan, 0, 0, 0]), True)
        assert not out.following and np.all(out.target_rad == 0.0)
    assert math.isnan(out.error_deg)


def test_core_fills_its_telemetry_channel():
    from teleop.controllers.camera_head_core import CAMERA_HEAD_CHANNEL
    from teleop.controllers.node_telemetry import node_channels
    from teleop.controllers.telemetry_schema import TelemetrySchema

    schema = TelemetrySchema("slave", (*node_channels("slave", 7), CAMERA_HEAD_CHANNEL))
    record = schema.new_record()
    core = CameraHeadCore(LIMITS, PERIOD_NS)
    head = camera_quaternion(np.radians([30.0, 0.0, 0.0]))
    measured = np.radians([1.0, 2.0, 3.0])
    for k in range(50):
        out = core.step(k * PERIOD_NS, measured, True, head, True)
        core.record_into(record, out)
    np.testing.assert_allclose(record["/slave/camera_head:target_rad"], out.target_rad, rtol=1e-6)
    np.testing.assert_allclose(record["/slave/camera_head:measured_rad"], measured, rtol=1e-6)
    assert record["/slave/camera_head:error_deg"] == pytest.approx(out.error_deg, rel=1e-6)
    assert record["/slave/camera_head:following"] and record["/slave/camera_head:enabled"]
