"""Moving a measured wrench between frames and points."""

from __future__ import annotations

import numpy as np


def sensor_wrench_to_world(R_world_sensor: np.ndarray, r_sensor_from_point: np.ndarray,
                           wrench_sensor: np.ndarray) -> np.ndarray:
    """[f, m] (6,) measured in a sensor frame -> world frame, moment about a point.

    R_world_sensor (3, 3); r_sensor_from_point (3,) [m], world frame: the sensor origin minus the point.
    m_point = R m_s + r x (R f_s). Scalar arithmetic: several times cheaper than numpy for 3-vectors.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_world_sensor.tolist()
    fsx, fsy, fsz, msx, msy, msz = wrench_sensor.tolist()
    rx, ry, rz = r_sensor_from_point.tolist()
    fx = r00 * fsx + r01 * fsy + r02 * fsz
    fy = r10 * fsx + r11 * fsy + r12 * fsz
    fz = r20 * fsx + r21 * fsy + r22 * fsz
    return np.array((
        fx, fy, fz,
        r00 * msx + r01 * msy + r02 * msz + ry * fz - rz * fy,
        r10 * msx + r11 * msy + r12 * msz + rz * fx - rx * fz,
        r20 * msx + r21 * msy + r22 * msz + rx * fy - ry * fx,
    ))


def world_wrench_to_sensor(R_world_sensor: np.ndarray, r_sensor_from_point: np.ndarray,
                           wrench_world: np.ndarray) -> np.ndarray:
    """The inverse of sensor_wrench_to_world: [f, m] (6,) world frame, moment about a point -> what a sensor
    at r_sensor_from_point from that point (world frame [m]) measures in its own frame.

    m_sensor = R^T (m_point - r x f).
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_world_sensor.tolist()
    fx, fy, fz, mx, my, mz = wrench_world.tolist()
    rx, ry, rz = r_sensor_from_point.tolist()
    mx -= ry * fz - rz * fy
    my -= rz * fx - rx * fz
    mz -= rx * fy - ry * fx
    return np.array((
        r00 * fx + r10 * fy + r20 * fz, r01 * fx + r11 * fy + r21 * fz, r02 * fx + r12 * fy + r22 * fz,
        r00 * mx + r10 * my + r20 * mz, r01 * mx + r11 * my + r21 * mz, r02 * mx + r12 * my + r22 * mz,
    ))


def rotate_wrench(R: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """[R f, R m] (6,): the same wrench about the same point, in a rotated frame."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    fx, fy, fz, mx, my, mz = wrench.tolist()
    return np.array((
        r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz, r20 * fx + r21 * fy + r22 * fz,
        r00 * mx + r01 * my + r02 * mz, r10 * mx + r11 * my + r12 * mz, r20 * mx + r21 * my + r22 * mz,
    ))
