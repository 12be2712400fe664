"""Unit quaternions for orientation, scalar first: q = [eta, eps_x, eps_y, eps_z] (the paper's {eta, eps}).

Conventions used everywhere in the project:
- q maps a vector from the body frame to the world frame, like the rotation matrix R_world_body.
- Angular velocities are expressed in the world frame unless a name says otherwise; the propagation rule is
  (12)-(13): eta' = -1/2 eps^T w, eps' = 1/2 E(eta, eps) w with E = eta I - S(eps), i.e. q' = 1/2 (0, w) * q.
- Errors are taken with the scalar part >= 0 (the shorter of the two equivalent rotations).

All functions are pure and real-time safe (no allocation beyond their small result arrays).
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers.scalars import floats

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
IDENTITY.setflags(write=False)


def hamilton(aw, ax, ay, az, bw, bx, by, bz) -> tuple[float, float, float, float]:
    """The Hamilton product a * b of two quaternions given as floats, as four floats (the scalar kernel of
    multiply and its variants, for hot paths that stay on floats)."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b, shape (4,)."""
    return np.array(hamilton(*floats(a), *floats(b)))


def conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    w, x, y, z = floats(q)
    return np.array((w, -x, -y, -z))


def multiply_conjugate(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b^-1 for unit quaternions, in one product."""
    bw, bx, by, bz = floats(b)
    return np.array(hamilton(*floats(a), bw, -bx, -by, -bz))


def multiply_conjugate_left(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 * b for unit quaternions, in one product."""
    aw, ax, ay, az = floats(a)
    return np.array(hamilton(aw, -ax, -ay, -az, *floats(b)))


def normalize(q: np.ndarray) -> np.ndarray:
    """q / |q|; raises ValueError for a zero or non-finite quaternion."""
    return np.array(normalized(*floats(q)))


def normalized(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """normalize of a quaternion given as floats, as four floats."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not (n > 1e-12 and math.isfinite(n)):
        raise ValueError(f"cannot normalise quaternion {(w, x, y, z)!r}: norm {n}")
    return w / n, x / n, y / n, z / n


def positive_scalar(q: np.ndarray) -> np.ndarray:
    """The same rotation with eta >= 0."""
    return -q if q[0] < 0.0 else q


def quaternion_of(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """from_rotation_vector of a rotation vector given as floats, as four floats."""
    angle = math.sqrt(x * x + y * y + z * z)
    half = 0.5 * angle
    # sin(h)/angle, with its series near zero so that tiny rotations stay exact
    k = math.sin(half) / angle if angle > 1e-8 else 0.5 - angle * angle / 48.0
    return math.cos(half), k * x, k * y, k * z


def from_rotation_vector(rv: np.ndarray) -> np.ndarray:
    """exp: rotation vector [rad] (axis * angle) -> unit quaternion."""
    return np.array(quaternion_of(*floats(rv)))


def rotation_vector_of(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """to_rotation_vector of a unit quaternion given as floats, as three floats."""
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    angle = 2.0 * math.atan2(s, w)
    k = angle / s if s > 1e-8 else 2.0 / w  # series: angle ~ 2 s / w
    return k * x, k * y, k * z


def to_rotation_vector(q: np.ndarray) -> np.ndarray:
    """log: unit quaternion -> rotation vector [rad] of the shorter rotation, angle in [0, pi]."""
    return np.array(rotation_vector_of(*floats(q)))


def error_floats(q_target, q) -> tuple[float, float, float]:
    """error_vector as three floats (for hot paths that stay on floats)."""
    bw, bx, by, bz = floats(q)
    return rotation_vector_of(*hamilton(*floats(q_target), bw, -bx, -by, -bz))


def error_vector(q_target: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of q_target * q^-1 (world frame): the rotation that takes q onto q_target."""
    return np.array(error_floats(q_target, q))


def integrate_world(q: np.ndarray, omega_world: np.ndarray, dt: float) -> np.ndarray:
    """One step on the group: q <- exp(dt w) * q, renormalised. omega_world [rad/s], dt [s]."""
    return normalize(multiply(from_rotation_vector(omega_world * dt), q))


def e_matrix(q: np.ndarray) -> np.ndarray:
    """E(eta, eps) = eta I - S(eps) of (11), shape (3, 3); S(a) b = a x b."""
    w, x, y, z = floats(q)
    return np.array(((w, z, -y), (-z, w, x), (y, -x, w)))


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix R_world_body of a unit quaternion, shape (3, 3)."""
    w, x, y, z = floats(q)
    return np.array(
        (
            (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
        )
    )


def from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (eta >= 0) of a rotation matrix (Shepperd's method, stable for every rotation)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = floats(R)
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    out = np.array(q)
    return -out if out[0] < 0.0 else out
