"""The slave's camera-head core: the operator's head orientation from the command -> the three drives' position
targets, one step per cycle.

It runs beside the SlaveCore, not inside it, because the camera head is a device of its own: its head
orientation missing must not fault or stop the arm, and the arm's FAULT must not blind the operator (the
cameras keep their last pose at rest). Whether a fault of its drives faults the arm is the wrapper's choice
(the slave node hands it to the SlaveCore as a device fault, rt/node_camera_head.py). `follow()` takes what the SlaveCore takes, the newest
valid CommandMessage decoded this cycle or None, keeps the last one while the link's LossPolicy says it may be
used (until LOST), and its quat_head and engage; with the camera head's measured angles it gives the drives'
targets (`step()` is the same with the head orientation and engage given directly):

- drives not enabled: the trajectory sits at the measured angles, so the target a drive sees when it enables
  is where it stands (CSP takes the target at once: any other value would be a jump);
- enabled, the command engaged and carrying a head orientation: the rate-limited trajectory
  (camera_head.AxisTrajectory) toward the head's angles within the limits, the head's velocity (from the last
  two distinct orientations) fed forward and the angles extrapolated at it for up to one sample interval;
- enabled otherwise (not engaged, no head tracked, link lost): the trajectory comes to rest where it is.
Engaging, losing and regaining the head or the link therefore never make a jump in position or velocity.
The pointing error (operator's head vs. the cameras as measured) is reported whenever a head orientation is
known, NaN otherwise.

Pure: t_ns passed in (dt from it), no I/O, no clocks, no logging.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teleop.controllers.camera_head import AxisTrajectory, CameraHeadLimits, head_angles, pointing_error_rad
from teleop.controllers.link_loss import LOST, LossPolicy
from teleop.controllers.messages import CommandMessage
from teleop.controllers.telemetry_schema import TelemetryChannel, TelemetryField, key

CAMERA_HEAD_CHANNEL = TelemetryChannel("/slave/camera_head", "teleop.CameraHead", (
    TelemetryField("target_rad", "float32", (3,), "rad", "pan, tilt, roll targets sent to the CSP drives"),
    TelemetryField("velocity_rad_s", "float32", (3,), "rad/s", "the trajectory's velocity"),
    TelemetryField("measured_rad", "float32", (3,), "rad", "pan, tilt, roll as the drives report them"),
    TelemetryField("error_deg", "float32", (), "deg", "operator's head vs. the cameras (NaN: no head)"),
    TelemetryField("following", "bool", (), "", "moving toward the operator's head"),
    TelemetryField("enabled", "bool", (), "", "every drive in OPERATION ENABLED")))
"""The camera head's channel, for the slave's TelemetrySchema (the node adds it when the head is configured)."""
_KEYS = {f.name: key(CAMERA_HEAD_CHANNEL, f) for f in CAMERA_HEAD_CHANNEL.fields}

PREDICT_MAX_S = 0.03
"""The head's angles come at the tracker's rate (60-120 Hz) and are held in between: the core extrapolates the
last two at their velocity for up to one sample interval, which takes the sample-and-hold delay out of the
following; samples further apart than this are not taken as a velocity (a stalled tracker, a lost link)."""
MAX_DT_S = 0.05
"""A gap between two steps longer than this (a stalled wrapper) is taken as this long: the trajectory never
jumps by a long dt times its velocity."""


@dataclass(slots=True)
class CameraHeadOutput:
    target_rad: np.ndarray  # (3,) pan, tilt, roll position targets for the CSP drives (the core's own array)
    velocity_rad_s: np.ndarray  # (3,) the trajectory's velocity
    following: bool  # moving toward the operator's head this cycle
    error_deg: float  # geodesic angle between the operator's head and the cameras as measured; NaN: no head


class CameraHeadCore:
    """One camera head with `limits`; period_ns: the nominal cycle (the first step's dt); loss: the slave's
    reaction to link loss (its [link_loss]), of which the camera head uses the stop: a command older than
    stop_after_ms is not followed."""

    def __init__(self, limits: CameraHeadLimits, period_ns: int, loss: LossPolicy = LossPolicy()):
        if period_ns <= 0:
            raise ValueError(f"period_ns {period_ns!r}: allowed > 0")
        self.limits = limits
        self.freshness = loss.freshness(period_ns)
        self._command: CommandMessage | None = None
        self.trajectory = AxisTrajectory(limits)
        self._period_ns = period_ns
        self._last_t_ns: int | None = None
        self._target = np.zeros(3)
        self._measured = np.zeros(3)
        self._enabled = False
        self._head = None  # the last distinct head angles (3,) and when they came
        self._head_t_ns = 0
        self._head_velocity = _STILL
        self._interval_ns = 0  # between the last two distinct head samples (0: none known)

    def follow(self, t_ns: int, measured_rad: np.ndarray, enabled: bool,
               peer: CommandMessage | None) -> CameraHeadOutput:
        """One cycle with peer the newest valid command decoded this cycle (None: none came)."""
        if peer is not None:
            self._command = peer
        if self.freshness.update(peer is not None) == LOST:
            self._command = None
        c = self._command
        if c is None:
            return self.step(t_ns, measured_rad, enabled, None, False)
        return self.step(t_ns, measured_rad, enabled, c.quat_head, bool(c.engage))

    def step(self, t_ns: int, measured_rad: np.ndarray, enabled: bool, quat_head: np.ndarray | None,
             engaged: bool) -> CameraHeadOutput:
        """One cycle at t_ns: measured_rad (3,) the drives' position actual [rad], enabled every drive in
        OPERATION ENABLED, quat_head the command's head orientation (None: not carried or no fresh command),
        engaged the command's engage flag."""
        dt_ns = self._period_ns if self._last_t_ns is None else t_ns - self._last_t_ns
        self._last_t_ns = t_ns
        dt_s = min(max(dt_ns, 1) * 1e-9, MAX_DT_S)
        traj = self.trajectory
        following = False
        if quat_head is not None and not math.isfinite(sum(float(v) * float(v) for v in quat_head)):
            quat_head = None  # never a motion from a bad value (the link's decoder refuses these already)
        if not enabled:
            traj.reset(measured_rad)
        else:
            following = engaged and quat_head is not None
            if following:
                goal, velocity = self._predict(t_ns, head_angles(quat_head, float(traj.position_rad[0])))
                traj.step(goal, dt_s, velocity)
            else:
                self._head = None
                traj.step(None, dt_s)
        self._target[:] = traj.position_rad  # the output is the core's own array, the trajectory's stays private
        error = math.degrees(pointing_error_rad(quat_head, measured_rad)) if quat_head is not None else math.nan
        self._measured, self._enabled = measured_rad, enabled
        return CameraHeadOutput(self._target, traj.velocity_rad_s, following, error)

    def record_into(self, record: np.ndarray, out: CameraHeadOutput) -> None:
        """Write this cycle's CAMERA_HEAD_CHANNEL fields into `record` (a record of a schema that has it)."""
        k = _KEYS
        record[k["target_rad"]] = out.target_rad
        record[k["velocity_rad_s"]] = out.velocity_rad_s
        record[k["measured_rad"]] = self._measured
        record[k["error_deg"]] = out.error_deg
        record[k["following"]] = out.following
        record[k["enabled"]] = self._enabled

    def _predict(self, t_ns: int, angles: tuple[float, float, float]) -> tuple[tuple, tuple]:
        """The head's angles extrapolated to t_ns and their velocity, from the last two distinct samples.

        A sample equal to the last one is no news (the command repeats the newest orientation every cycle):
        the head counts as still once no new angles came for 1.5 sample intervals, so a head that stops is
        not extrapolated past where it stopped by more than one interval's motion."""
        if self._head is None:
            self._head, self._head_t_ns, self._interval_ns = angles, t_ns, 0
            self._head_velocity = _STILL
        elif angles != self._head:
            gap_ns = t_ns - self._head_t_ns
            moving = 0 < gap_ns <= PREDICT_MAX_S * 1e9
            if moving:
                g = 1e9 / gap_ns
                self._head_velocity = tuple((a - b) * g for a, b in zip(angles, self._head))
            else:
                self._head_velocity = _STILL
            self._head, self._head_t_ns, self._interval_ns = angles, t_ns, gap_ns if moving else 0
        age_ns = t_ns - self._head_t_ns
        if not self._interval_ns or 2 * age_ns > 3 * self._interval_ns:
            return self._head, _STILL
        ahead_s = min(age_ns, self._interval_ns) * 1e-9
        return tuple(a + v * ahead_s for a, v in zip(self._head, self._head_velocity)), self._head_velocity


_STILL = (0.0, 0.0, 0.0)
