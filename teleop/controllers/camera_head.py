"""The camera head that follows the operator's head: head orientation -> pan, tilt, roll targets.

The camera head is a 3-DoF pan-tilt-roll gimbal on the slave: R_base_cameras = Rz(pan) Ry(tilt) Rx(roll), the
cameras looking along their x axis (at pan = tilt = roll = 0 along the base's x). The operator's head
orientation comes in the master's base frame (the HMD tracker's frame aligned with it at set-up); the slave's
camera-head base is taken as the same frame, so the mapping is the ZYX angles of R_base_head:

1. `head_angles`: ZYX (yaw, pitch, roll) of the head quaternion, the yaw taken on the branch nearest the current
   pan (no 360 deg swing when the head turns through +-180 deg), then clipped to the head's joint limits;
2. `AxisTrajectory` per axis: a rate-limited trajectory toward that target, |v| <= v_max and |a| <= a_max,
   braking so that it stops on the target (relative speed sqrt(2 a_max d) at distance d, the target's own
   velocity fed forward) and never passes a joint limit: at engage it starts from the measured angles at rest, so neither engaging nor a target at a limit
   makes a jump in position or velocity;
3. `pointing_error_rad`: the geodesic angle between the operator's head and the cameras (full orientation,
   roll included), the figure a user judges the camera head by.

Pure and real-time safe: floats and (3,) arrays in, no I/O, no clocks (dt passed in), no logging.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teleop.schema import spec

AXES = ("pan", "tilt", "roll")
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, kw_only=True)
class CameraHeadLimits:
    """The camera head's joint, velocity and acceleration limits, per axis in the order pan, tilt, roll."""

    lower_deg: tuple[float, ...] = spec((-170.0, -60.0, -30.0), length=3, ge=-180.0, le=180.0,
                                        doc="lower joint limits pan, tilt, roll [deg]")
    upper_deg: tuple[float, ...] = spec((170.0, 60.0, 30.0), length=3, ge=-180.0, le=180.0,
                                        doc="upper joint limits pan, tilt, roll [deg]")
    velocity_deg_s: tuple[float, ...] = spec((600.0, 400.0, 300.0), length=3, gt=0.0, le=3600.0,
                                             doc="velocity limits of the trajectory [deg/s]")
    acceleration_deg_s2: tuple[float, ...] = spec((6000.0, 5000.0, 4000.0), length=3, gt=0.0, le=100000.0,
                                                  doc="acceleration limits of the trajectory [deg/s^2]")

    def __post_init__(self):
        for i, axis in enumerate(AXES):
            if not self.lower_deg[i] < self.upper_deg[i]:
                raise ValueError(f"lower_deg = {list(self.lower_deg)}: the {axis} limit {self.lower_deg[i]} must "
                                 f"be < upper_deg {self.upper_deg[i]}")

    def arrays_rad(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lower, upper, velocity, acceleration) as (3,) arrays [rad, rad/s, rad/s^2]."""
        return tuple(np.radians(np.array(v, dtype=float)) for v in
                     (self.lower_deg, self.upper_deg, self.velocity_deg_s, self.acceleration_deg_s2))


def head_angles(quat_head: np.ndarray, pan_near_rad: float = 0.0) -> tuple[float, float, float]:
    """ZYX angles (yaw, pitch, roll) [rad] of a unit quaternion [w, x, y, z] (R = Rz(yaw) Ry(pitch) Rx(roll)),
    the yaw on the branch nearest pan_near_rad (yaw + 2 pi k), pitch in [-pi/2, pi/2]."""
    w, x, y, z = (float(v) for v in quat_head)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    yaw += TWO_PI * round((pan_near_rad - yaw) / TWO_PI)
    return yaw, pitch, roll


def camera_quaternion(angles_rad: np.ndarray) -> np.ndarray:
    """The cameras' orientation [w, x, y, z] in the head's base for (pan, tilt, roll) [rad]: Rz Ry Rx."""
    hp, ht, hr = 0.5 * angles_rad[0], 0.5 * angles_rad[1], 0.5 * angles_rad[2]
    cp, sp, ct, st, cr, sr = math.cos(hp), math.sin(hp), math.cos(ht), math.sin(ht), math.cos(hr), math.sin(hr)
    return np.array([cp * ct * cr + sp * st * sr, cp * ct * sr - sp * st * cr,
                     cp * st * cr + sp * ct * sr, sp * ct * cr - cp * st * sr])


def pointing_error_rad(quat_head, angles_rad) -> float:
    """Geodesic angle [rad] in [0, pi] between the operator's head and the cameras at angles_rad."""
    hp, ht, hr = 0.5 * float(angles_rad[0]), 0.5 * float(angles_rad[1]), 0.5 * float(angles_rad[2])
    cp, sp, ct, st, cr, sr = math.cos(hp), math.sin(hp), math.cos(ht), math.sin(ht), math.cos(hr), math.sin(hr)
    w, x, y, z = (float(v) for v in quat_head)
    dot = (w * (cp * ct * cr + sp * st * sr) + x * (cp * ct * sr - sp * st * cr)
           + y * (cp * st * cr + sp * ct * sr) + z * (sp * ct * cr - cp * st * sr))
    dot = abs(dot) / math.sqrt(w * w + x * x + y * y + z * z)
    return 2.0 * math.acos(1.0 if dot > 1.0 else dot)


class AxisTrajectory:
    """Rate-limited trajectories of the three axes toward their targets, inside [lower, upper] [rad].

    `step(target, dt_s, target_velocity)` advances one cycle: the velocity moves by at most a_max dt toward
    v_ff + sign(e) s(|e|), s the speed relative to the target from which a_max still stops on it (see
    _stopping_speed), capped by v_max, so the trajectory stops on a still target without overshooting it and
    follows a moving one without lag; every target is clipped to the limits first, and the speed toward a limit
    is never more than stops at it, so the trajectory never passes a limit. target None decelerates to rest at
    a_max. `reset(angles)` starts at rest at the measured angles (engage).

    On floats, axis by axis: a dozen numpy calls on (3,) arrays cost ten times as much as the arithmetic."""

    def __init__(self, limits: CameraHeadLimits):
        lower, upper, v_max, a_max = limits.arrays_rad()
        self._axes = tuple(zip(lower.tolist(), upper.tolist(), v_max.tolist(), a_max.tolist()))
        self.lower, self.upper, self.v_max, self.a_max = lower, upper, v_max, a_max
        self.position_rad = np.zeros(3)
        self.velocity_rad_s = np.zeros(3)

    def reset(self, angles_rad: np.ndarray) -> None:
        """At rest at angles_rad, as measured (a head beyond a limit comes back inside at the rate limits)."""
        self.position_rad[:] = angles_rad
        self.velocity_rad_s[:] = 0.0

    def step(self, target_rad: np.ndarray | None, dt_s: float, target_velocity_rad_s: np.ndarray | None = None
             ) -> np.ndarray:
        """The next position (3,) [rad]; the arrays returned are the object's own (copy what is kept).

        target_velocity_rad_s: how fast the target moves (feed-forward; None: at rest). The braking law then
        acts on the speed relative to the target, so a moving target is followed without the lag
        v^2 / (2 a_max) a pure braking law has."""
        pos, vel = self.position_rad, self.velocity_rad_s
        for i, (lo, hi, v_max, a_max) in enumerate(self._axes):
            p, v = float(pos[i]), float(vel[i])
            a_dt = a_max * dt_s
            if target_rad is None:
                v_want = 0.0
                target = v_ff = 0.0
            else:
                raw = float(target_rad[i])
                target = lo if raw < lo else hi if raw > hi else raw
                v_ff = 0.0 if target_velocity_rad_s is None or target != raw else float(target_velocity_rad_s[i])
                v_ff = v_max if v_ff > v_max else -v_max if v_ff < -v_max else v_ff
                e = target - p
                sgn = 1.0 if e > 0.0 else -1.0 if e < 0.0 else 0.0
                v_want = v_ff + sgn * _stopping_speed(abs(e), sgn * (v - v_ff), a_max, dt_s)
                v_want = v_max if v_want > v_max else -v_max if v_want < -v_max else v_want
                # and no faster toward the target than stops where the target would stop braking at a_max
                # from now: a target that brakes harder (a head ending a quick turn) is not overshot far
                if sgn * v_want > 0.0:
                    ahead = v_ff * v_ff / (2.0 * a_max) if sgn * v_ff > 0.0 else 0.0
                    cap = _stopping_speed(abs(e) + ahead, sgn * v, a_max, dt_s)
                    if sgn * v_want > cap:
                        v_want = sgn * cap
            # never faster toward a limit than it can still stop at it: the limits are never passed
            up = _stopping_speed(hi - p if hi > p else 0.0, v, a_max, dt_s)
            down = _stopping_speed(p - lo if p > lo else 0.0, -v, a_max, dt_s)
            v_want = up if v_want > up else -down if v_want < -down else v_want
            dv = v_want - v
            v_new = v + (a_dt if dv > a_dt else -a_dt if dv < -a_dt else dv)
            p_new = p + 0.5 * (v + v_new) * dt_s
            # the last step lands on the target at its velocity when that is within this step's acceleration:
            # the discrete braking law alone would circle the target by ever smaller steps
            if (target_rad is not None and abs(target - p - 0.5 * (v + v_ff) * dt_s) <= 0.5 * a_dt * dt_s
                    and abs(v - v_ff) <= a_dt):
                p_new, v_new = target, v_ff
            # the limits are a last guard that never moves the trajectory: not further out than the limit or
            # than where it is (a head measured beyond a limit at engage comes back at the rate limits)
            lo_g = lo if lo < p else p
            hi_g = hi if hi > p else p
            if p_new > hi_g:
                p_new, v_new = hi_g, 0.0
            elif p_new < lo_g:
                p_new, v_new = lo_g, 0.0
            pos[i], vel[i] = p_new, v_new
        return pos


def _stopping_speed(distance: float, v_toward: float, a_max: float, dt_s: float) -> float:
    """The largest speed toward a point `distance` away that this step may end at and still stop on the point
    at a_max (trapezoidal integration: the step moves (v + v_new) dt / 2, stopping from v_new takes
    v_new^2 / (2 a_max)); v_toward: the speed toward it now."""
    room = distance - 0.5 * v_toward * dt_s
    if room < 0.0:
        room = 0.0
    a_dt = a_max * dt_s
    return 0.5 * (math.sqrt(a_dt * a_dt + 8.0 * a_max * room) - a_dt)
