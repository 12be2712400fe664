"""What the operator feels: the free-space buzz without the intent's drift, torques per axis, per phase."""

import math

import numpy as np
import pytest

from teleop.sim_hw.cycle_record import CycleRecord
from teleop.sim_hw.operator_feel import operator_feel

PERIOD_S = 1e-3
N = 4000


def record_with(force_operator, torque_operator, torque_slave) -> CycleRecord:
    rec = CycleRecord(N)
    rec.master_wrench_operator[:] = np.hstack([force_operator, torque_operator])
    rec.slave_wrench_measured[:] = np.hstack([np.zeros((N, 3)), torque_slave])
    return rec


def test_a_buzz_on_a_drifting_push_is_measured_without_the_drift():
    """A 2 N push rising over 2 s (the intent) with a 250 Hz, 0.3 N buzz on y: the buzz alone is reported."""
    t = np.arange(N) * PERIOD_S
    drift = 2.0 * np.clip(t / 2.0, 0, 1) ** 2 * (3 - 2 * np.clip(t / 2.0, 0, 1))  # smooth step, 0.25 Hz
    buzz = 0.3 * np.sin(2 * math.pi * 250.0 * t)
    force = np.stack([drift, drift + buzz, np.zeros(N)], axis=1)
    rec = record_with(force, np.zeros((N, 3)), np.zeros((N, 3)))
    free = np.ones(N, bool)
    free[:300] = free[-300:] = False
    r = operator_feel(rec, np.eye(3), PERIOD_S, free, np.zeros(N, bool))
    assert r["free_space_force_rms_n"][1] == pytest.approx(0.3 / math.sqrt(2), rel=0.03)
    assert r["free_space_force_peak_n"][1] == pytest.approx(0.3, rel=0.03)
    assert r["free_space_force_rms_n"][0] < 0.01 and r["free_space_force_peak_n"][0] < 0.01  # drift only
    assert r["free_space_force_rms_n"][2] == 0.0


def test_torques_are_whole_per_axis_in_the_slave_frame_and_per_phase():
    """Operator torque rotated by R_slave_master over free space; the slave's measured torque over contact."""
    R_slave_master = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    torque_master = np.tile([0.5, 0.0, -1.4], (N, 1))
    torque_slave = np.tile([0.0, 0.0, -0.15], (N, 1))
    torque_slave[N // 2 + 100] = [0.0, 2.0, -0.15]  # a spike inside contact
    free = np.zeros(N, bool)
    free[: N // 2] = True
    contact = ~free
    r = operator_feel(record_with(np.zeros((N, 3)), torque_master, torque_slave), R_slave_master, PERIOD_S, free,
                      contact)
    np.testing.assert_allclose(r["free_space_torque_rms_nm"], [0.0, 0.5, 1.4], atol=1e-12)
    np.testing.assert_allclose(r["free_space_torque_peak_nm"], [0.0, 0.5, 1.4], atol=1e-12)
    np.testing.assert_allclose(r["contact_torque_rms_nm"], [0.0, math.sqrt(4.0 / (N // 2)), 0.15], atol=1e-12)
    np.testing.assert_allclose(r["contact_torque_peak_nm"], [0.0, 2.0, 0.15], atol=1e-12)


def test_a_phase_that_did_not_occur_gives_none():
    rec = record_with(np.ones((N, 3)), np.ones((N, 3)), np.ones((N, 3)))
    r = operator_feel(rec, np.eye(3), PERIOD_S, np.zeros(N, bool), np.zeros(N, bool))
    assert all(v is None for v in r.values()), r
