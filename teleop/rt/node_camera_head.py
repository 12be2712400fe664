"""The slave node's camera head (`[hardware.camera_head]`): its CSP drives (drivers/camera_head_drives.py) and
the camera-head core (controllers/camera_head_core.py) beside the SlaveCore, in the node's loop thread.

- `configure(clock, timeout_ns)` at start-up, before the arm's hardware is waited for (not real-time): opens the
  head's bus and sets each drive up (NMT, SDO, CSP), again every 0.2 s while the drives do not answer (a
  simulator started after the node); `activate()` with the arm's hardware.
- `step(t_ns, command)` each cycle, never blocking: the drives' read, the core's follow() of the newest valid
  command decoded this cycle (None: none came; the core keeps the last one until the slave's loss policy says
  LOST, and holds when the command carries no head orientation), the drives' write. It returns the head's fault
  as one line naming the drive ('' when none): the node hands it to its core as a device fault.
- `record_into(record)` fills the slave record's CAMERA_HEAD_CHANNEL; `summary()` the report's `camera_head`.
- `close()` at the stop: the drives commanded disabled, the bus released.

The figures are those of `teleop sim look-around` (sim_hw/camera_head_metrics.py) over the last HISTORY_S of
the run, with one difference the node cannot avoid: the operator's head is known to the slave only as it
arrives in the commands, so the latency is counted from a head orientation's arrival at the slave (on the
slave's clock) to the cameras' motion; the tracker's sampling and the link's one-way delay (the report's
link RTT / 2) come before it.
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers.camera_head import head_angles
from teleop.controllers.camera_head_core import CameraHeadCore
from teleop.controllers.link_loss import LossPolicy
from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.drivers.camera_head_drives import CameraHeadDrives
from teleop.rt.node_hardware import configure_with_retry
from teleop.sim_hw.camera_head_metrics import summarize_camera_head

HISTORY_S = 60.0
"""The report's figures cover the run's last this many seconds (the history is allocated at start-up)."""


class NodeCameraHead:
    """The camera head of `cfg` on a node of period period_ns whose core reacts to link loss with `loss`."""

    def __init__(self, cfg: CameraHeadConfig, period_ns: int, loss: LossPolicy, history_s: float = HISTORY_S):
        self.cfg = cfg
        self.drives = CameraHeadDrives(cfg, period_ns)
        self.core = CameraHeadCore(cfg.limits, period_ns, loss)
        self._history = _History(max(2, int(history_s * 1e9 / period_ns)))
        self._out = None
        self._reading = None
        self._pan_near = 0.0
        self._head = np.full(3, math.nan)  # the last head orientation's angles (NaN: none known yet)

    # --- start-up and stop (not real-time) -------------------------------------------------------------
    def configure(self, clock, timeout_ns: int, stopping=lambda: False) -> None:
        """Open the head's bus and set its drives up; HardwareError naming the drive when they do not answer
        within timeout_ns."""
        configure_with_retry(self.drives.configure, "the camera head", clock, timeout_ns, stopping)

    def activate(self) -> None:
        self.drives.activate()

    def reset(self) -> None:
        """Leave a fault of the head (with the node's reset): a fault that persists comes back in the reads."""
        self.drives.reset()

    def close(self, t_ns: int) -> None:
        """The drives commanded disabled (one head cycle), the bus released; safe twice, never raises."""
        try:
            self.drives.deactivate()
            target = self._out.target_rad if self._out is not None else np.zeros(3)
            for _ in range(self.cfg.cycle_divider):  # the next write that sends is this head cycle's
                self.drives.write(t_ns, target)
        except Exception:  # noqa: BLE001 - the bus is released below whatever happened
            pass
        self.drives.close()

    # --- one cycle (real-time safe) ----------------------------------------------------------------------
    def step(self, t_ns: int, command) -> str:
        """command: the CommandMessage decoded this cycle, or None. The head's fault ('' when none)."""
        reading = self.drives.read(t_ns)
        out = self.core.follow(t_ns, reading.q_rad, reading.enabled, command)
        self.drives.write(t_ns, out.target_rad)
        self._reading, self._out = reading, out
        if out.following:
            quat = command.quat_head if command is not None and command.quat_head is not None else None
            if quat is not None:  # a new orientation came this cycle (else the last one still holds)
                yaw, pitch, roll = head_angles(quat, self._pan_near)
                self._pan_near = yaw
                self._head[0], self._head[1], self._head[2] = yaw, pitch, roll
        self._history.push(t_ns, self._head, reading.q_rad, out.target_rad, out.velocity_rad_s, out.error_deg,
                           out.following, reading.enabled)
        return reading.fault

    def record_into(self, record: np.ndarray) -> None:
        if self._out is not None:
            self.core.record_into(record, self._out)

    # --- the report ------------------------------------------------------------------------------------
    def summary(self) -> dict:
        """The report's camera_head: latency and pointing error p50/p99, the drives' counters."""
        h = self._history.ordered()
        report = {"latency_ms_p50": None, "latency_ms_p99": None, "latency_samples": 0, "error_deg_p50": None,
                  "error_deg_p99": None, "following_s": 0.0, "enabled_s": 0.0, "window_s": 0.0,
                  "fault": self.drives.fault or None, "counters": dict(self.drives.counters)}
        if h is None:
            return report
        t_s, head, camera, target, velocity, error, following, enabled = h
        known = np.isfinite(head[:, 0])
        if known.any():  # before the first head orientation: the first one (no crossing is counted there)
            head[:np.argmax(known)] = head[np.argmax(known)]
            figures = summarize_camera_head(t_s, head, camera, velocity, error, following, enabled)
            report["latency_ms_p50"] = figures["camera_head_latency_ms_p50"]
            report["latency_ms_p99"] = figures["camera_head_latency_ms_p99"]
            report["latency_samples"] = figures["camera_head_latency_samples"]
        err = error[following & np.isfinite(error)]
        if err.size:
            report["error_deg_p50"] = round(float(np.percentile(err, 50)), 3)
            report["error_deg_p99"] = round(float(np.percentile(err, 99)), 3)
        dt = float(t_s[1] - t_s[0]) if t_s.size > 1 else 0.0
        report["following_s"] = round(float(following.sum()) * dt, 3)
        report["enabled_s"] = round(float(enabled.sum()) * dt, 3)
        report["window_s"] = round(float(t_s[-1] - t_s[0]), 3)
        return report


class _History:
    """The last `n` cycles of the head, pre-allocated (a ring): what summary() computes the figures from."""

    def __init__(self, n: int):
        self.n = n
        self.k = 0
        self.t_ns = np.zeros(n, dtype=np.int64)
        self.head = np.zeros((n, 3))
        self.camera = np.zeros((n, 3))
        self.target = np.zeros((n, 3))
        self.velocity = np.zeros((n, 3))
        self.error = np.zeros(n)
        self.following = np.zeros(n, dtype=bool)
        self.enabled = np.zeros(n, dtype=bool)

    def push(self, t_ns, head, camera, target, velocity, error, following, enabled) -> None:
        i = self.k % self.n
        self.t_ns[i] = t_ns
        self.head[i] = head
        self.camera[i] = camera
        self.target[i] = target
        self.velocity[i] = velocity
        self.error[i] = error
        self.following[i] = following
        self.enabled[i] = enabled
        self.k += 1

    def ordered(self):
        """(t_s, head, camera, target, velocity, error, following, enabled) oldest first; None under 2 cycles.
        The cycles' times are taken as uniform (the metrics' assumption): the nominal period from the first."""
        m = min(self.k, self.n)
        if m < 2:
            return None
        start = self.k % self.n if self.k > self.n else 0
        idx = (np.arange(m) + start) % self.n
        t = self.t_ns[idx]
        period_s = float(t[-1] - t[0]) / (m - 1) * 1e-9
        t_s = np.arange(m) * period_s
        return (t_s, self.head[idx].copy(), self.camera[idx].copy(), self.target[idx].copy(),
                self.velocity[idx].copy(), self.error[idx].copy(), self.following[idx].copy(),
                self.enabled[idx].copy())
