"""Engagement (clutch): offsets captured, scaling, no jump at engage, re-engage or scale change."""

import numpy as np
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.engagement import Clutch
from teleop.controllers.slave_params import EngagementParams


def master_path(t):
    p = np.array([0.1 * np.sin(t), 0.05 * np.cos(2 * t), 0.02 * t])
    q = quat.from_rotation_vector(np.array([0.3 * np.sin(t), 0.2 * t, -0.1]))
    return p, q


def test_engaging_holds_the_slave_pose_exactly_then_follows_master_increments():
    clutch = Clutch(EngagementParams(position_scale=0.5, rotation_slave_master=(0.0, 0.0, np.pi / 2)))
    p_s, q_s = np.array([0.5, 0.0, 0.3]), quat.from_rotation_vector(np.array([np.pi, 0, 0]))
    clutch.hold(p_s, q_s)
    p0, q0 = master_path(0.0)
    p, q = clutch.update(True, p0, q0)
    np.testing.assert_array_equal(p, p_s)
    np.testing.assert_allclose(q, q_s, atol=1e-15)
    p1, q1 = master_path(0.7)
    p, q = clutch.update(True, p1, q1)
    R_sm = quat.to_matrix(quat.from_rotation_vector(np.array([0, 0, np.pi / 2])))
    np.testing.assert_allclose(p, p_s + 0.5 * R_sm @ (p1 - p0), atol=1e-15)
    # the master's rotation increment, seen in the slave base, applied to the slave's start orientation
    delta_master = quat.to_matrix(q1) @ quat.to_matrix(q0).T
    np.testing.assert_allclose(quat.to_matrix(q), R_sm @ delta_master @ R_sm.T @ quat.to_matrix(q_s), atol=1e-12)


def test_disengage_holds_and_reengage_never_jumps():
    clutch = Clutch(EngagementParams())
    clutch.hold(np.zeros(3), quat.IDENTITY)
    targets = []
    engaged = [True] * 100 + [False] * 50 + [True] * 100
    for k, e in enumerate(engaged):
        p_m, q_m = master_path(0.01 * k + (5.0 if k >= 150 else 0.0))  # the master moved a lot while released
        targets.append(clutch.update(e, p_m, q_m))
    steps = [np.linalg.norm(targets[k + 1][0] - targets[k][0]) for k in range(len(targets) - 1)]
    assert max(steps) < 0.002  # a master step is ~1 mm; the 5 s jump of the master never shows
    np.testing.assert_array_equal(targets[120][0], targets[99][0])  # held while disengaged


def test_scale_change_reanchors_without_jump():
    clutch = Clutch(EngagementParams(position_scale=1.0))
    clutch.hold(np.zeros(3), quat.IDENTITY)
    clutch.update(True, np.zeros(3), quat.IDENTITY)
    before, _ = clutch.update(True, np.array([0.1, 0, 0]), quat.IDENTITY)
    clutch.set_scale(0.25, np.array([0.1, 0, 0]), quat.IDENTITY)
    same, _ = clutch.update(True, np.array([0.1, 0, 0]), quat.IDENTITY)
    after, _ = clutch.update(True, np.array([0.2, 0, 0]), quat.IDENTITY)
    np.testing.assert_allclose(same, before)
    np.testing.assert_allclose(after - same, [0.025, 0, 0])
    with pytest.raises(ValueError):
        clutch.set_scale(0.0, np.zeros(3), quat.IDENTITY)
