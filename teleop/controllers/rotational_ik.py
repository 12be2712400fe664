"""Pseudoinverse control (7) of ViSHaRD10's rotational joints q_rot_star = [q5*, q8*, q9, q10] [rad].

The handle orientation is R_handle = Rz(q5*) Ry(q8*) Rx(q9) Rz(q10) (R_world_handle). Its angular velocity
(world frame) is w = J_rot q_rot_star' with the columns of J_rot (3, 4) the joint axes in the world:
    a5 = z,   a8 = Rz(q5*) y,   a9 = Rz(q5*) Ry(q8*) x,   a10 = Rz(q5*) Ry(q8*) Rx(q9) z.
By Cauchy-Binet the manipulability is m = sqrt(det(J_rot J_rot^T)) = sqrt(2 (cos^2 q8* + sin^2 q8* cos^2 q9)):
at most sqrt(2) (q8* = 0 or q9 = 0), zero only at q8* = +-pi/2 with q9 = +-pi/2, independent of q5*, q10.

Rates (7): q_rot_star' = J^# w + (I - J^# J) alpha grad m, computed as alpha grad m + J^# (w - J alpha grad m)
(the same expression), with J^# = J^T (J J^T + lambda^2 I)^-1, the 3x3 inverse by cofactors and
lambda^2 = d (1 - m / DAMPING_ONSET)^2 below DAMPING_ONSET (d = manipulability_damping), zero above.
The step closes the loop on orientation: w = w_ref + K_o error_vector(quat_ref, R_handle(q_rot_star)).

All functions are pure and real-time safe (scalars through `math`, small result arrays).
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers import quaternion
from teleop.controllers.master_params import MasterIKParams
from teleop.controllers.scalars import floats

SQRT2 = math.sqrt(2.0)
MAX_MANIPULABILITY = SQRT2
# below this m, J^# is damped (m is sqrt(2) at best, so this is the last ~20 % of the range)
DAMPING_ONSET = 0.3


def handle_quaternion_floats(q5, q8, q9, q10) -> tuple[float, float, float, float]:
    """Rz(q5) Ry(q8) Rx(q9) Rz(q10) as [w, x, y, z], four floats: the product of the four half-angle quaternions
    (handle_quaternion's scalar kernel, for hot paths that stay on floats)."""
    h = 0.5 * q5
    c5, s5 = math.cos(h), math.sin(h)
    h = 0.5 * q8
    c8, s8 = math.cos(h), math.sin(h)
    h = 0.5 * q9
    c9, s9 = math.cos(h), math.sin(h)
    h = 0.5 * q10
    c10, s10 = math.cos(h), math.sin(h)
    # qz(q5) qy(q8)
    aw, ax, ay, az = c5 * c8, -s5 * s8, c5 * s8, s5 * c8
    # * qx(q9)
    bw, bx, by, bz = aw * c9 - ax * s9, aw * s9 + ax * c9, ay * c9 + az * s9, az * c9 - ay * s9
    # * qz(q10)
    return bw * c10 - bz * s10, bx * c10 + by * s10, by * c10 - bx * s10, bz * c10 + bw * s10


def handle_quaternion(q_rot_star: np.ndarray) -> np.ndarray:
    """R_handle = Rz(q5*) Ry(q8*) Rx(q9) Rz(q10) as a unit quaternion [w, x, y, z], shape (4,)."""
    return np.array(handle_quaternion_floats(*floats(q_rot_star)))


def _axes(c5, s5, c8, s8, c9, s9):
    """World-frame joint axes a8, a9, a10 (a5 = z), as tuples."""
    a8 = (-s5, c5, 0.0)
    a9 = (c5 * c8, s5 * c8, -s8)
    a10 = (c5 * s8 * c9 + s5 * s9, s5 * s8 * c9 - c5 * s9, c8 * c9)
    return a8, a9, a10


def rotational_jacobian(q_rot_star: np.ndarray) -> np.ndarray:
    """J_rot (3, 4): world-frame handle angular velocity [rad/s] per q_rot_star' [rad/s]."""
    q5, q8, q9, _ = floats(q_rot_star)
    a8, a9, a10 = _axes(math.cos(q5), math.sin(q5), math.cos(q8), math.sin(q8), math.cos(q9), math.sin(q9))
    return np.array(
        (
            (0.0, a8[0], a9[0], a10[0]),
            (0.0, a8[1], a9[1], a10[1]),
            (1.0, a8[2], a9[2], a10[2]),
        )
    )


def _manipulability(c8, s8, c9, s9) -> tuple[float, float, float]:
    """(m, dm/dq8*, dm/dq9); the gradient is set to zero at the singular point itself (m = 0)."""
    m = math.sqrt(2.0 * (c8 * c8 + s8 * s8 * c9 * c9))
    if m < 1e-12:
        return m, 0.0, 0.0
    # m^2 = 2 (c8^2 + s8^2 c9^2): d(m^2) = 2 m dm
    return m, -2.0 * s8 * c8 * s9 * s9 / m, -2.0 * s8 * s8 * s9 * c9 / m


def manipulability(q_rot_star: np.ndarray) -> float:
    """m = sqrt(det(J_rot J_rot^T)), in [0, sqrt(2)]."""
    _, q8, q9, _ = floats(q_rot_star)
    return _manipulability(math.cos(q8), math.sin(q8), math.cos(q9), math.sin(q9))[0]


def manipulability_gradient(q_rot_star: np.ndarray) -> np.ndarray:
    """dm/d(q_rot_star) [1/rad], shape (4,): zero in q5* and q10, which do not change m."""
    _, q8, q9, _ = floats(q_rot_star)
    _, g8, g9 = _manipulability(math.cos(q8), math.sin(q8), math.cos(q9), math.sin(q9))
    return np.array((0.0, g8, g9, 0.0))


class RotationalIK:
    """(7) with orientation feedback, for the parameters of MasterIKParams. Holds no state between steps.

    What it achieves (tests/test_vishard10_kinematics.py), at 1 kHz with the default gains (K_o = 30/s,
    alpha = 2): on smooth random orientation paths turning the handle through up to 2 pi about the vertical and
    tilting it up to ~85 deg, m stays >= 0.45 (observed >= 0.61) and the orientation error <= 1e-3 rad
    (observed <= 1.7e-4 rad), |q9| <= 1.45 rad. Holding an orientation, the self-motion climbs to m = sqrt(2).
    The gradient is a local method: on q8* = +-q9 it has no component along the self-motion (m is at a minimum
    of the self-motion there), so a tilt shared equally between q8* and q9 leaves that balance only slowly.
    Joint limits are not enforced here; the null-space term keeps q8*, q9 near zero.
    """

    def __init__(self, params: MasterIKParams):
        self.params = params
        self._k_o = float(params.orientation_gain_per_s)
        self._alpha = float(params.nullspace_gain)
        self._damping = float(params.manipulability_damping)

    def _rates(self, q5, q8, q9, wx, wy, wz) -> tuple[float, float, float, float]:
        """(7) for the world angular velocity (wx, wy, wz) [rad/s] at (q5*, q8*, q9): q_rot_star' [rad/s]."""
        c5, s5 = math.cos(q5), math.sin(q5)
        c8, s8 = math.cos(q8), math.sin(q8)
        c9, s9 = math.cos(q9), math.sin(q9)
        a8, a9, a10 = _axes(c5, s5, c8, s8, c9, s9)
        m, g8, g9 = _manipulability(c8, s8, c9, s9)
        alpha = self._alpha
        g8 *= alpha
        g9 *= alpha
        # v = w - J (alpha grad m); grad m has entries in q8*, q9 only
        vx = wx - a8[0] * g8 - a9[0] * g9
        vy = wy - a8[1] * g8 - a9[1] * g9
        vz = wz - a8[2] * g8 - a9[2] * g9
        # A = J J^T + lambda^2 I (symmetric); a5 = z contributes 1 to A_zz
        lam2 = 0.0
        if m < DAMPING_ONSET:
            r = 1.0 - m / DAMPING_ONSET
            lam2 = self._damping * r * r
        x8, y8, z8 = a8
        x9, y9, z9 = a9
        x10, y10, z10 = a10
        axx = x8 * x8 + x9 * x9 + x10 * x10 + lam2
        axy = x8 * y8 + x9 * y9 + x10 * y10
        axz = x8 * z8 + x9 * z9 + x10 * z10
        ayy = y8 * y8 + y9 * y9 + y10 * y10 + lam2
        ayz = y8 * z8 + y9 * z9 + y10 * z10
        azz = 1.0 + z8 * z8 + z9 * z9 + z10 * z10 + lam2
        # y = A^-1 v by cofactors
        c00 = ayy * azz - ayz * ayz
        c01 = axz * ayz - axy * azz
        c02 = axy * ayz - axz * ayy
        c11 = axx * azz - axz * axz
        c12 = axy * axz - axx * ayz
        c22 = axx * ayy - axy * axy
        inv_det = 1.0 / (axx * c00 + axy * c01 + axz * c02)
        yx = (c00 * vx + c01 * vy + c02 * vz) * inv_det
        yy = (c01 * vx + c11 * vy + c12 * vz) * inv_det
        yz = (c02 * vx + c12 * vy + c22 * vz) * inv_det
        # q' = alpha grad m + J^T y
        return (
            yz,
            g8 + x8 * yx + y8 * yy + z8 * yz,
            g9 + x9 * yx + y9 * yy + z9 * yz,
            x10 * yx + y10 * yy + z10 * yz,
        )

    def rates(self, q_rot_star: np.ndarray, omega_world: np.ndarray) -> np.ndarray:
        """(7) open loop: q_rot_star' [rad/s], shape (4,), for the handle angular velocity [rad/s] (world, (3,))."""
        q5, q8, q9, _ = floats(q_rot_star)
        wx, wy, wz = floats(omega_world)
        return np.array(self._rates(q5, q8, q9, wx, wy, wz))

    def step(
        self, q_rot_star: np.ndarray, quat_ref: np.ndarray, omega_ref_world: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """One control period: (q_rot_star at t + dt (4,) [rad], q_rot_star' (4,) [rad/s]).

        quat_ref: reference handle orientation [w, x, y, z] at t; omega_ref_world: its angular velocity [rad/s]
        (world, (3,)); dt [s]. The rate is (7) for w = omega_ref + K_o error_vector(quat_ref, R_handle), so
        the integrated joints converge to the reference instead of drifting.
        """
        q, dq = self.step_floats(floats(q_rot_star), floats(quat_ref), floats(omega_ref_world), dt)
        return np.array(q), np.array(dq)

    def step_floats(self, q_rot_star, quat_ref, omega_ref_world, dt: float) -> tuple[tuple, tuple]:
        """step on floats (sequences of Python floats in): (q_rot_star at t + dt, q_rot_star'), four floats each."""
        q5, q8, q9, q10 = q_rot_star
        wx, wy, wz = omega_ref_world
        hw, hx, hy, hz = handle_quaternion_floats(q5, q8, q9, q10)
        # error_vector(quat_ref, R_handle) on floats
        ex, ey, ez = quaternion.rotation_vector_of(*quaternion.hamilton(*quat_ref, hw, -hx, -hy, -hz))
        k = self._k_o
        d5, d8, d9, d10 = self._rates(q5, q8, q9, wx + k * ex, wy + k * ey, wz + k * ez)
        return (q5 + dt * d5, q8 + dt * d8, q9 + dt * d9, q10 + dt * d10), (d5, d8, d9, d10)
