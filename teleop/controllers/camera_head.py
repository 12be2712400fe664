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


def pointing_error_rad(quat_head: np.ndarray, angles_rad: np.ndarray) -> float:
    """Geodesic angle [rad] in [0, pi] between the operator's head and the cameras at angles_rad."""
    q = camera_quaternion(angles_rad)
    dot = abs(float(np.dot(q, quat_head)) / float(np.linalg.norm(quat_head)))
    return 2.0 * math.acos(1.0 if dot > 1.0 else dot)


class AxisTrajectory:
    """Rate-limited trajectories of the three axes toward their targets, inside [lower, upper] [rad].

    `step(target, dt_s)` advances one cycle: the velocity moves toward the braking-limited velocity
    sign(e) min(v_max, sqrt(2 a_max |e|)) by at most a_max dt, so the trajectory stops on the target without
    overshooting it (up to one cycle's a_max dt^2), and every target is clipped to the limits first, so it
    never passes a limit. target None decelerates to rest at a_max. `reset(angles)` starts at rest at the
    measured angles (engage)."""

    def __init__(self, limits: CameraHeadLimits):
        self.lower, self.upper, self.v_max, self.a_max = limits.arrays_rad()
        self.position_rad = np.zeros(3)
        self.velocity_rad_s = np.zeros(3)

    def reset(self, angles_rad: np.ndarray) -> None:
        """At rest at angles_rad, as measured (a head beyond a limit comes back inside at the rate limits)."""
        self.position_rad = np.array(angles_rad, dtype=float)
        self.velocity_rad_s = np.zeros(3)

    def step(self, target_rad: np.ndarray | None, dt_s: float, target_velocity_rad_s: np.ndarray | None = None
             ) -> np.ndarray:
        """The next position (3,) [rad]; the arrays returned are the object's own (copy what is kept).

        target_velocity_rad_s: how fast the target moves (feed-forward; None: at rest). The braking law then
        acts on the speed relative to the target, so a moving target is followed without the lag
        v^2 / (2 a_max) a pure braking law has."""
        v, a_max, v_max = self.velocity_rad_s, self.a_max, self.v_max
        p = self.position_rad
        if target_rad is None:
            v_want = np.zeros(3)
        else:
            target = np.clip(target_rad, self.lower, self.upper)
            v_ff = np.zeros(3) if target_velocity_rad_s is None else np.clip(target_velocity_rad_s, -v_max, v_max)
            v_ff = np.where(target == target_rad, v_ff, 0.0)  # a target held at a limit does not move
            e = target - p
            s = np.sign(e)
            v_want = np.clip(v_ff + s * _stopping_speed(np.abs(e), s * (v - v_ff), a_max, dt_s), -v_max, v_max)
        # never faster toward a limit than it can still stop at it: the limits are never passed, whatever the
        # target does
        v_want = np.minimum(v_want, _stopping_speed(np.maximum(self.upper - p, 0.0), v, a_max, dt_s))
        v_want = np.maximum(v_want, -_stopping_speed(np.maximum(p - self.lower, 0.0), -v, a_max, dt_s))
        dv = np.clip(v_want - v, -a_max * dt_s, a_max * dt_s)
        v_new = v + dv
        p_new = p + 0.5 * (v + v_new) * dt_s
        # the limits are a last guard that never moves the trajectory: it may not go further out than the limit
        # or than where it is (a head measured beyond a limit at engage comes back at the rate limit)
        lower = np.minimum(self.lower, p)
        upper = np.maximum(self.upper, p)
        clipped = np.clip(p_new, lower, upper)
        v_new = np.where(clipped != p_new, 0.0, v_new)
        self.position_rad, self.velocity_rad_s = clipped, v_new
        return self.position_rad


def _stopping_speed(distance: np.ndarray, v_toward: np.ndarray, a_max: np.ndarray, dt_s: float) -> np.ndarray:
    """The largest speed toward a point `distance` away that this step may end at and still stop on the point
    at a_max (trapezoidal integration: the step moves (v + v_new) dt / 2, stopping from v_new takes
    v_new^2 / (2 a_max)); v_toward: the speed toward it now."""
    room = np.maximum(distance - 0.5 * v_toward * dt_s, 0.0)
    a_dt = a_max * dt_s
    return 0.5 * (np.sqrt(a_dt * a_dt + 8.0 * a_max * room) - a_dt)
