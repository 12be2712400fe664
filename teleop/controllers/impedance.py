"""Quaternion-based position-based impedance (8)-(15) of the slave.

The desired frame (p_d, Q_d) from the master is made compliant by the measured wrench h = [f, mu], the wrench
the tool applies to the environment, world frame, at the tool point:
  (8)  M_p p_dc'' + D_p p_dc' + K_p p_dc = f
  (9)  M_o w_dc'  + D_o w_dc  + K_o eps_dc = mu,  K_o = 2 E^T(eta_dc, eps_dc) K'_o  (10)-(11)
  (14) p_c = p_d - p_dc,  (15) Q_c = Q_dc^-1 * Q_d
The displacement Q_dc propagates by (12)-(13) with w_dc in the world frame, so the compliant frame gives way
by the inverse of the displacement, applied on the world side (the orientation analogue of (14)).

Discretisation: each axis is stepped with the exact ZOH of its linear part (second_order.py). The translation
(8) is linear, so its samples are those of the analytic solution. For the rotation the linear part is the
spring K'_o phi on a coordinate phi that starts each sample at log(Q_dc) and moves with w_dc; the rest of the
spring, N = K'_o phi - 2 E^T K'_o eps (third order in the angle), is an input: an exponential Runge-Kutta
step of second order (ETD2RK) holds N at its value at the start (predictor), evaluates it again at the
predicted end and adds the exact response to N ramping between the two (corrector, first-order hold). The
increment of phi is applied on the group, Q_dc <- exp(dphi) * Q_dc, so Q_dc stays a unit quaternion. Error
against the ODE: second order in dt at any angle (a release from 170 deg lands 0.008 deg off at 1 kHz,
where holding N over the sample gave 2.65 deg). The linear part is stable at any dt (ZOH); N is explicit, so
the step assumes N slow against the sample: sqrt(2 K'_o / M_o) dt is 0.07 with the shipped gains at 1 kHz,
and settings near 1 have not been tested.

Bound: about a principal axis the spring is K'_o sin(theta), largest at 90 deg. A larger moment has no
equilibrium, and past 90 deg the spring weakens: the compliant frame would spin without end. The angle of
Q_dc is therefore limited to rotation_limit_rad (at most 90 deg): at the limit the frame is held on its
boundary and the part of w_dc that would take it further is removed.
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers import quaternion as quat
from teleop.controllers.scalars import floats
from teleop.controllers.second_order import SecondOrderZOH
from teleop.controllers.slave_params import ImpedanceParams


def _sampled(c: tuple, x: float, v: float, u: float) -> tuple[float, float]:
    """One axis of the sampled second-order system over one sample, floats: (x, v) under the input u held over
    it, with c = (a11, a12, a21, a22, b1, b2) of its zero-order-hold discretisation (SecondOrderZOH)."""
    a11, a12, a21, a22, b1, b2 = c
    return a11 * x + a12 * v + b1 * u, a21 * x + a22 * v + b2 * u


class PositionBasedImpedance:
    """Compliant frame from the desired frame and the measured wrench; explicit state, dt fixed at build."""

    def __init__(self, params: ImpedanceParams, dt: float):
        self._k_rot = tuple(float(k) for k in params.stiffness_n_m_per_rad)
        # one 6-axis system: [p_dc (3), phi (3)] with velocities [p_dc', w_dc]
        self._zoh = SecondOrderZOH(
            np.array(params.mass_kg + params.inertia_kg_m2),
            np.array(params.damping_n_s_per_m + params.damping_n_m_s_per_rad),
            np.array(params.stiffness_n_per_m + params.stiffness_n_m_per_rad),
            dt,
        )
        z = self._zoh
        self._coeffs = [tuple(float(a[i]) for a in (z.a11, z.a12, z.a21, z.a22, z.b1, z.b2)) for i in range(6)]
        self._ramp = [(float(z.r1[i]), float(z.r2[i])) for i in range(3, 6)]
        self._angle_max = float(params.rotation_limit_rad)
        self._cos_half_limit = math.cos(0.5 * self._angle_max)
        if not 0.0 < self._angle_max <= math.pi:  # pi: no limit (the config allows at most pi/2)
            raise ValueError(f"impedance rotation_limit_rad = {self._angle_max}: allowed (0, pi]")
        self.reset()

    def reset(self) -> None:
        """No displacement, at rest: the compliant frame equals the desired frame."""
        self._p_dc = [0.0, 0.0, 0.0]  # the state as floats: the step does scalar arithmetic on it
        self._v_dc = [0.0, 0.0, 0.0]
        self._omega_dc = [0.0, 0.0, 0.0]
        self._quat_dc = (1.0, 0.0, 0.0, 0.0)

    @property
    def quat_dc(self) -> np.ndarray:
        """The displacement Q_dc [w, x, y, z] (4,), unit quaternion (a copy; assigning it sets the state)."""
        return np.array(self._quat_dc)

    @quat_dc.setter
    def quat_dc(self, q) -> None:
        w, x, y, z = (float(c) for c in q)
        self._quat_dc = (w, x, y, z)

    @property
    def p_dc(self) -> np.ndarray:
        """Position displacement p_dc [m] (3,), world frame (a copy)."""
        return np.array(self._p_dc)

    @property
    def v_dc(self) -> np.ndarray:
        """Its rate p_dc' [m/s] (3,) (a copy)."""
        return np.array(self._v_dc)

    @property
    def omega_dc(self) -> np.ndarray:
        """Angular velocity of the displacement w_dc [rad/s] (3,), world frame (a copy)."""
        return np.array(self._omega_dc)

    def rotational_spring_torque(self) -> np.ndarray:
        """K_o eps_dc = 2 E^T(eta, eps) K'_o eps [N m] (3,), the spring term of (9) with (10)-(11)."""
        return np.array(self._spring_torque(self._quat_dc))

    def _spring_torque(self, q) -> tuple[float, float, float]:
        # E^T = eta I + S(eps), so 2 E^T k = 2 (eta k + eps x k) with k = K'_o eps
        w, x, y, z = q
        kx, ky, kz = self._k_rot[0] * x, self._k_rot[1] * y, self._k_rot[2] * z
        return (
            2.0 * (w * kx + y * kz - z * ky),
            2.0 * (w * ky + z * kx - x * kz),
            2.0 * (w * kz + x * ky - y * kx),
        )

    def _remainder(self, w, x, y, z, phi_x, phi_y, phi_z) -> tuple[float, float, float]:
        """N = K'_o phi - 2 E^T K'_o eps [N m] (3,) at the orientation (w, x, y, z) and chart coordinate phi."""
        kx, ky, kz = self._k_rot
        sx, sy, sz = kx * x, ky * y, kz * z  # K'_o eps, then 2 E^T of it as in _spring_torque
        return (
            kx * phi_x - 2.0 * (w * sx + y * sz - z * sy),
            ky * phi_y - 2.0 * (w * sy + z * sx - x * sz),
            kz * phi_z - 2.0 * (w * sz + x * sy - y * sx),
        )

    def step(self, p_d: np.ndarray, quat_d: np.ndarray, wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance one sample; returns the compliant frame (p_c [m] (3,), Q_c (4,)). Real-time safe.

        wrench: [f (N), mu (N m)] (6,), applied by the tool to the environment, world frame, tool point.
        """
        p_c, quat_c = self.step_floats(floats(p_d), floats(quat_d), wrench.tolist())
        return np.array(p_c), np.array(quat_c)

    def step_floats(self, p_d, quat_d, wrench) -> tuple[tuple, tuple]:
        """`step` on sequences of floats, p_d (3), quat_d (4) and wrench (6), returning (p_c, Q_c) as tuples of
        floats: for the pipeline, which has them. Scalar arithmetic on floats, one sampled step per axis
        (_sampled): several times cheaper than numpy on (6,) arrays."""
        qw, qx, qy, qz = self._quat_dc
        phi_x, phi_y, phi_z = quat.rotation_vector_of(qw, qx, qy, qz)
        n_x, n_y, n_z = self._remainder(qw, qx, qy, qz, phi_x, phi_y, phi_z)
        fx, fy, fz, mx, my, mz = wrench
        mx += n_x  # predictor: N held over the sample
        my += n_y
        mz += n_z
        x0, x1, x2 = self._p_dc
        v0, v1, v2 = self._v_dc
        w0, w1, w2 = self._omega_dc
        cx, cy, cz, crx, cry, crz = self._coeffs
        xn0, vn0 = _sampled(cx, x0, v0, fx)
        xn1, vn1 = _sampled(cy, x1, v1, fy)
        xn2, vn2 = _sampled(cz, x2, v2, fz)
        r0, o0 = _sampled(crx, phi_x, w0, mx)
        r1, o1 = _sampled(cry, phi_y, w1, my)
        r2, o2 = _sampled(crz, phi_z, w2, mz)
        # corrector: N at the predicted end, and the response to N ramping from its start value to that
        ew, ex, ey, ez = quat.hamilton(*quat.quaternion_of(r0 - phi_x, r1 - phi_y, r2 - phi_z), qw, qx, qy, qz)
        e_x, e_y, e_z = self._remainder(ew, ex, ey, ez, r0, r1, r2)
        (s1, s2), (t1, t2), (u1, u2) = self._ramp
        dn = e_x - n_x
        r0 += s1 * dn
        o0 += s2 * dn
        dn = e_y - n_y
        r1 += t1 * dn
        o1 += t2 * dn
        dn = e_z - n_z
        r2 += u1 * dn
        o2 += u2 * dn
        self._p_dc = [xn0, xn1, xn2]
        self._v_dc = [vn0, vn1, vn2]
        self._omega_dc = [o0, o1, o2]
        dq = quat.quaternion_of(r0 - phi_x, r1 - phi_y, r2 - phi_z)
        self._quat_dc = aw, ax, ay, az = self._limited(quat.normalized(*quat.hamilton(*dq, qw, qx, qy, qz)))
        px, py, pz = p_d
        bw, bx, by, bz = quat_d
        return (px - xn0, py - xn1, pz - xn2), quat.hamilton(aw, -ax, -ay, -az, bw, bx, by, bz)  # Q_dc^-1 * Q_d

    def _limited(self, q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        """q, or its rotation brought back to rotation_limit_rad with the outward part of w_dc removed."""
        if abs(q[0]) >= self._cos_half_limit:  # angle = 2 acos|eta| within the limit: the usual case, cheaply
            return q
        rx, ry, rz = quat.rotation_vector_of(*q)
        angle = math.sqrt(rx * rx + ry * ry + rz * rz)
        if angle <= self._angle_max:
            return q
        ux, uy, uz = rx / angle, ry / angle, rz / angle
        wx, wy, wz = self._omega_dc
        outward = wx * ux + wy * uy + wz * uz  # d(angle)/dt = u . w_dc
        if outward > 0.0:
            self._omega_dc = [wx - outward * ux, wy - outward * uy, wz - outward * uz]
        a = self._angle_max
        return quat.quaternion_of(a * ux, a * uy, a * uz)
