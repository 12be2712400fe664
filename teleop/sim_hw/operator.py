"""The human at the master's handle: an arm impedance pulling the handle toward a scripted intent.

The intent is a list of waypoints (time, position, orientation, and optionally a maximum push force). Between
two waypoints the position moves with minimum-jerk timing, s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero velocity
and acceleration at both ends), and the orientation turns by slerp with the same s: q(s) = exp(s r) q_0, r the
rotation vector of q_1 q_0^-1 (the shorter way), so the intended angular velocity is s' r (world frame). Before
the first waypoint and after the last the intent holds still.

What the hand applies to the handle (world frame, force at the handle point, [N, N m]):

    f   = sat_Fmax( K (x_i - x) + D v_i )   - D v     - m a
    tau = sat_Tmax( K_r e_R + D_r w_i )     - D_r w   - I alpha

e_R the rotation vector of R_i R^T (the rotation that takes the handle onto the intent, world frame), a and
alpha the handle's linear and angular acceleration. Away from the limits this is the arm impedance
K (x_i - x) + D (v_i - v) - m a. sat_F scales a vector down to the magnitude F: the arm's active push (its
muscles: the spring toward the intent and the intent's velocity) is bounded, its passive damping -D v is not,
so pressing the handle against a stiff object does not build up force without bound and the hand still damps
a bouncing handle. A waypoint's push force (or the arm's max_force_n where it gives none) bounds the segments
on both sides of it: between two waypoints F_max is the smaller of their two, before the first and after the
last waypoint it is that waypoint's, so the way into a contact, the contact and the way out are all limited.
The limit is how contact stops the operator: once the handle is blocked (v = 0) the force stays at F_max while
the intent goes on, and when the intent turns back the force falls as soon as the intent is within F_max / K
of the handle. Place contact waypoints about that far beyond the surface (a few cm) so the hand presses with
F_max and lets go promptly.

This is what the master's JR3 measures. For the plant, `spring_damper_wrench` is the same without the hand's
inertia: adding the hand's mass and inertia to the handle body and applying that avoids an algebraic loop in
the acceleration. Deterministic: a pure function of t [s] and the handle's state, no clock, no randomness.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from teleop.controllers import quaternion
from teleop.controllers.scalars import floats
from teleop.errors import ConfigError
from teleop.schema import spec, validate_instance

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]


@dataclass(frozen=True, kw_only=True)
class ArmImpedance:
    """The operator's arm at the handle, per axis (isotropic). Ranges are those of a human arm (DESIGN §9)."""

    mass_kg: float = spec(2.0, ge=1.0, le=3.0, doc="hand and arm mass moving with the handle")
    damping_n_s_per_m: float = spec(15.0, ge=5.0, le=25.0)
    stiffness_n_per_m: float = spec(500.0, ge=100.0, le=1000.0, doc="the grip pulling toward the intent")
    inertia_kg_m2: float = spec(0.005, ge=0.0, le=0.05, doc="hand about the grip (0.002-0.02 typical)")
    damping_n_m_s_per_rad: float = spec(0.2, ge=0.0, le=5.0, doc="wrist damping (0.05-0.5 typical)")
    stiffness_n_m_per_rad: float = spec(5.0, ge=0.0, le=50.0, doc="wrist stiffness (1-20 typical)")
    max_force_n: float = spec(50.0, gt=0, doc="the arm's strongest push, when a waypoint sets none")
    max_torque_nm: float = spec(3.0, gt=0, doc="the wrist's strongest twist")

    def __post_init__(self):
        validate_instance(self)


@dataclass(frozen=True, kw_only=True)
class Waypoint:
    time_s: float = spec(ge=0, doc="when the intent arrives here")
    position_m: Vec3 = spec(doc="handle position, master base frame [m]")
    orientation_wxyz: Vec4 = spec((1.0, 0.0, 0.0, 0.0), doc="handle orientation, unit quaternion [w, x, y, z]")
    max_push_force_n: float = spec(0.0, ge=0, doc="force limit on the segments to and from here; 0 = none")

    def __post_init__(self):
        validate_instance(self)
        if sum(c * c for c in self.orientation_wxyz) < 1e-12:
            raise ValueError(f"orientation_wxyz = {list(self.orientation_wxyz)}: must be a non-zero quaternion")


@dataclass(frozen=True, kw_only=True)
class OperatorParams:
    arm: ArmImpedance = field(default_factory=ArmImpedance)
    waypoints: tuple[Waypoint, ...] = spec(min_length=1, doc="the intent, in time order")

    def __post_init__(self):
        if not self.waypoints or not all(isinstance(w, Waypoint) for w in self.waypoints):
            raise ConfigError(f"OperatorParams: waypoints = {self.waypoints!r}: expected one or more Waypoint")
        times = [w.time_s for w in self.waypoints]
        for i in range(1, len(times)):
            if not times[i] > times[i - 1]:
                raise ValueError(
                    f"waypoints[{i}].time_s = {times[i]!r}: "
                    f"must be later than waypoints[{i - 1}].time_s = {times[i - 1]!r}"
                )


class Operator:
    """The operator's hand; `wrench_on_handle` once per master plant sub-step (or control cycle)."""

    def __init__(self, params: OperatorParams):
        self.params = params
        arm = params.arm
        self._m, self._d, self._k = arm.mass_kg, arm.damping_n_s_per_m, arm.stiffness_n_per_m
        self._i, self._dr, self._kr = arm.inertia_kg_m2, arm.damping_n_m_s_per_rad, arm.stiffness_n_m_per_rad
        self._tmax = arm.max_torque_nm
        wps = params.waypoints
        quats = [quaternion.normalize(np.array(w.orientation_wxyz)) for w in wps]
        for j in range(1, len(quats)):  # consecutive quaternions on the same hemisphere: slerp the short way
            if float(quats[j] @ quats[j - 1]) < 0.0:
                quats[j] = -quats[j]
        self._times = [w.time_s for w in wps]
        self._limits = [w.max_push_force_n if w.max_push_force_n > 0.0 else arm.max_force_n for w in wps]
        self._segment_limits = [min(a, b) for a, b in zip(self._limits, self._limits[1:])]
        # per segment j (waypoint j -> j + 1): t0, 1/T, p0, dp, q0, rotation vector r, |r|
        self._segments = []
        for j in range(len(wps) - 1):
            r = quaternion.to_rotation_vector(quaternion.multiply_conjugate(quats[j + 1], quats[j]))
            self._segments.append((
                wps[j].time_s, 1.0 / (wps[j + 1].time_s - wps[j].time_s), wps[j].position_m,
                tuple((np.array(wps[j + 1].position_m) - np.array(wps[j].position_m)).tolist()),
                tuple(quats[j].tolist()), tuple(r.tolist()), float(np.linalg.norm(r)),
            ))
        self._first = (tuple(wps[0].position_m), tuple(quats[0].tolist()))
        self._last = (tuple(wps[-1].position_m), tuple(quats[-1].tolist()))

    def _intent(self, t: float):
        """((x, y, z), (qw, qx, qy, qz), (vx, vy, vz), (wx, wy, wz), F_max) at t, as floats."""
        times = self._times
        if t <= times[0] or len(times) == 1:
            p, q = self._first if t <= times[0] else self._last
            return p, q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self._limits[0 if t <= times[0] else -1]
        if t >= times[-1]:
            return self._last[0], self._last[1], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self._limits[-1]
        j = bisect.bisect_right(times, t) - 1
        t0, inv_T, (px, py, pz), (dx, dy, dz), (qw, qx, qy, qz), (rx, ry, rz), angle = self._segments[j]
        tau = (t - t0) * inv_T
        tau2 = tau * tau
        s = tau2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
        ds = 30.0 * tau2 * (1.0 - tau) * (1.0 - tau) * inv_T
        p = (px + s * dx, py + s * dy, pz + s * dz)
        v = (ds * dx, ds * dy, ds * dz)
        w = (ds * rx, ds * ry, ds * rz)
        if angle > 1e-12:
            half = 0.5 * s * angle
            c, k = math.cos(half), math.sin(half) / angle
            aw, ax, ay, az = c, k * rx, k * ry, k * rz
            q = (  # exp(s r) * q0
                aw * qw - ax * qx - ay * qy - az * qz,
                aw * qx + ax * qw + ay * qz - az * qy,
                aw * qy - ax * qz + ay * qw + az * qx,
                aw * qz + ax * qy - ay * qx + az * qw,
            )
        else:
            q = (qw, qx, qy, qz)
        return p, q, v, w, self._segment_limits[j]

    def intent(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The intended handle pose and twist at t [s]: position (3,) [m], quaternion (4,) [w, x, y, z],
        velocity (3,) [m/s], angular velocity (3,) [rad/s], world frame."""
        p, q, v, w, _ = self._intent(t)
        return np.array(p), np.array(q), np.array(v), np.array(w)

    def intent_position(self, t: float) -> tuple[float, float, float]:
        """The intended handle position at t [s] [m], world frame (intent()'s first part, as floats)."""
        return self._intent(t)[0]

    def push_limit_n(self, t: float) -> float:
        """The push limit F_max [N] in effect at t [s]."""
        return self._intent(t)[4]

    def spring_damper_wrench(self, t: float, p, R, v, w) -> np.ndarray:
        """The arm's wrench on the handle (6,) [N, N m], active part saturated, without the hand's inertia.

        t [s]; handle position p (3,) [m], orientation R (3, 3) (R_world_handle), velocity v (3,) [m/s] and
        angular velocity w (3,) [rad/s], world frame.
        """
        return np.array(self._spring_damper(t, p, R, v, w))

    def spring_damper_floats(self, t: float, p, R, v, w) -> tuple[float, float, float, float, float, float]:
        """spring_damper_wrench as six floats (fx, fy, fz, mx, my, mz), for a caller that goes on in floats."""
        return self._spring_damper(t, p, R, v, w)

    def wrench_on_handle(self, t: float, p, R, v, w, a) -> np.ndarray:
        """What the hand applies to the handle (6,) [N, N m], world frame: what the master's JR3 measures.

        As spring_damper_wrench, minus the hand's inertia: a is the handle's acceleration, (6,) [linear (3,)
        m/s^2, angular (3,) rad/s^2] world frame, or (3,) linear only (no rotational inertia term).
        """
        fx, fy, fz, mx, my, mz = self._spring_damper(t, p, R, v, w)
        a = floats(a)
        m = self._m
        fx -= m * a[0]
        fy -= m * a[1]
        fz -= m * a[2]
        if len(a) == 6:
            i = self._i
            mx -= i * a[3]
            my -= i * a[4]
            mz -= i * a[5]
        return np.array((fx, fy, fz, mx, my, mz))

    def _spring_damper(self, t, p, R, v, w):
        (xi, yi, zi), (qw, qx, qy, qz), (vxi, vyi, vzi), (wxi, wyi, wzi), f_max = self._intent(t)
        x, y, z = floats(p)
        vx, vy, vz = floats(v)
        k, d = self._k, self._d
        fx = k * (xi - x) + d * vxi
        fy = k * (yi - y) + d * vyi
        fz = k * (zi - z) + d * vzi
        f2 = fx * fx + fy * fy + fz * fz
        if f2 > f_max * f_max:
            scale = f_max / math.sqrt(f2)
            fx, fy, fz = fx * scale, fy * scale, fz * scale
        # R_i of the intent quaternion, then e_R = log(R_i R^T) from the skew part and trace of R_i R^T
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = floats(R)
        i00 = 1.0 - 2.0 * (qy * qy + qz * qz)
        i01 = 2.0 * (qx * qy - qw * qz)
        i02 = 2.0 * (qx * qz + qw * qy)
        i10 = 2.0 * (qx * qy + qw * qz)
        i11 = 1.0 - 2.0 * (qx * qx + qz * qz)
        i12 = 2.0 * (qy * qz - qw * qx)
        i20 = 2.0 * (qx * qz - qw * qy)
        i21 = 2.0 * (qy * qz + qw * qx)
        i22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        # (R_i R^T)[a][b] = row a of R_i . row b of R
        sx = (i20 * r10 + i21 * r11 + i22 * r12) - (i10 * r20 + i11 * r21 + i12 * r22)
        sy = (i00 * r20 + i01 * r21 + i02 * r22) - (i20 * r00 + i21 * r01 + i22 * r02)
        sz = (i10 * r00 + i11 * r01 + i12 * r02) - (i00 * r10 + i01 * r11 + i02 * r12)
        trace = (i00 * r00 + i01 * r01 + i02 * r02) + (i10 * r10 + i11 * r11 + i12 * r12) + (
            i20 * r20 + i21 * r21 + i22 * r22)
        sin_angle = 0.5 * math.sqrt(sx * sx + sy * sy + sz * sz)
        angle = math.atan2(sin_angle, 0.5 * (trace - 1.0))
        # angle / (2 sin angle), its series near zero; at angle ~ pi the axis is undefined: no torque
        g = 0.5 + angle * angle / 12.0 if sin_angle < 1e-6 else 0.5 * angle / sin_angle
        if sin_angle < 1e-6 and trace < 0.0:
            g = 0.0
        kr, dr = self._kr, self._dr
        wx, wy, wz = floats(w)
        mx = kr * g * sx + dr * wxi
        my = kr * g * sy + dr * wyi
        mz = kr * g * sz + dr * wzi
        m2 = mx * mx + my * my + mz * mz
        t_max = self._tmax
        if m2 > t_max * t_max:
            scale = t_max / math.sqrt(m2)
            mx, my, mz = mx * scale, my * scale, mz * scale
        return fx - d * vx, fy - d * vy, fz - d * vz, mx - dr * wx, my - dr * wy, mz - dr * wz


class HandOnPlant:
    """The operator as a plant's external wrench: `(p, R, v, w, dt) -> (6,)`, called once per sub-step.

    Evaluates `spring_damper_wrench` at its own time, which starts at start_time_s [s] and advances by dt per
    call (t = start + sum of the dt so far, so the intent is taken at the start of each sub-step). The hand's
    inertia is left to the plant (add the hand's mass to the handle body); the JR3 reading with the handle's
    acceleration is `operator.wrench_on_handle`.
    """

    def __init__(self, operator: Operator, start_time_s: float = 0.0):
        self.operator = operator
        self.time_s = float(start_time_s)

    def __call__(self, p, R, v, w, dt: float) -> np.ndarray:
        wrench = self.operator.spring_damper_wrench(self.time_s, p, R, v, w)
        self.time_s += dt
        return wrench
