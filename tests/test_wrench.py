"""Moving wrenches between a sensor frame and the world frame about a point: the two maps are inverse."""

import numpy as np

from teleop.controllers import quaternion as quat
from teleop.controllers.wrench import rotate_wrench, sensor_wrench_to_world, world_wrench_to_sensor


def test_world_to_sensor_and_back_is_the_identity():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.normal(size=4)
        R = quat.to_matrix(q / np.linalg.norm(q))
        r = rng.normal(size=3) * 0.2
        w = rng.normal(size=6) * 10
        np.testing.assert_allclose(sensor_wrench_to_world(R, r, world_wrench_to_sensor(R, r, w)), w, atol=1e-12)
        np.testing.assert_allclose(world_wrench_to_sensor(R, r, sensor_wrench_to_world(R, r, w)), w, atol=1e-12)


def test_a_force_at_the_point_is_seen_with_its_lever_at_the_sensor():
    """A sensor 0.12 m above a tool tip pushed sideways by 10 N feels 10 N and 1.2 N m."""
    R = np.eye(3)
    r_sensor_from_tip = np.array([0.0, 0.0, 0.12])
    measured = world_wrench_to_sensor(R, r_sensor_from_tip, np.array([10.0, 0, 0, 0, 0, 0]))
    # moment about the sensor of a force at the tip: (tip - sensor) x f = (0, 0, -0.12) x (10, 0, 0)
    np.testing.assert_allclose(measured, [10.0, 0, 0, 0, -1.2, 0], atol=1e-12)


def test_rotating_a_wrench_keeps_force_and_moment_magnitudes():
    R = quat.to_matrix(quat.from_rotation_vector(np.array([0.3, -1.0, 2.0])))
    w = np.array([1.0, 2.0, 3.0, -0.5, 0.1, 0.7])
    out = rotate_wrench(R, w)
    np.testing.assert_allclose(out[:3], R @ w[:3])
    np.testing.assert_allclose(np.linalg.norm(out[3:]), np.linalg.norm(w[3:]))
