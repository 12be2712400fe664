"""The camera head following the operator's head, in lockstep on a virtual clock (`teleop sim look-around`).

The chain the two nodes run for the cameras, each link of it the production code on the bytes it carries:

  master: the simulated HMD tracker (sim_hw/hmd_tracker_sim.py) samples the scripted head motion at its rate
          and emits hmd_codec datagrams; the HMD driver (drivers/hmd_tracker.py) takes them (handed over in
          memory, the same path read() feeds from its socket) -> the head orientation, or None when stale;
          the command packet carries it (link/packets.py FLAG_HEAD) through the master's LinkSession;
  link:   the in-memory link (delay, loss from the simulation's config) carrying the encoded packets;
  slave:  the slave's LinkSession checks the packet, the link's freshness grades its age (the command is
          dropped when LOST); the camera-head core (controllers/camera_head_core.py) maps the head to pan, tilt,
          roll targets; the CSP drives' host driver (drivers/camera_head_drives.py) sends them over python-can
          (the `virtual` interface, in-process) to the simulated drives and head (sim_hw/camera_head_sim.py).

The arms are not part of this run: the command's pose is held (the operator holds the handle still while
looking around), which keeps the figures those of the camera head alone. The operator engages at
ENGAGE_AT_S with the camera head parked away from where the head looks, so the run shows the engage too.
Nothing sleeps and nothing reads a clock past set-up: bit-for-bit repeatable for a seed.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np

from teleop.controllers.camera_head import head_angles
from teleop.controllers.camera_head_core import CameraHeadCore
from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.drivers.camera_head_drives import CameraHeadDrives
from teleop.drivers.hmd_config import HmdConfig
from teleop.drivers.hmd_tracker import HmdTracker
from teleop.errors import SimulationError
from teleop.link.freshness import LOST, LossPolicy
from teleop.link.packets import TYPE_COMMAND, TYPE_FEEDBACK
from teleop.link.session import LinkSession
from teleop.sim_hw.camera_head_metrics import summarize_camera_head
from teleop.sim_hw.camera_head_sim import CameraHeadSim
from teleop.sim_hw.head_motion import HeadMotion
from teleop.sim_hw.hmd_tracker_sim import HmdTrackerSim
from teleop.sim_hw.memory_link import MemoryLink

ENGAGE_AT_S = 0.2
CAMERA_START_DEG = (20.0, -10.0, 5.0)
"""Where the camera head is parked at the start: away from the head's first orientation (straight ahead)."""
_P_HANDLE = np.array([0.0, 0.0, 0.0])
_Q_HANDLE = np.array([1.0, 0.0, 0.0, 0.0])
_ZERO3 = np.zeros(3)
_channels = itertools.count()


@dataclass
class LookAroundRecord:
    """One row per cycle."""

    t_s: np.ndarray  # (k,)
    head_rad: np.ndarray  # (k, 3) the operator's head, ZYX angles (what the operator did)
    camera_rad: np.ndarray  # (k, 3) the camera head as its drives report it
    target_rad: np.ndarray  # (k, 3) the trajectory sent to the drives
    target_velocity_rad_s: np.ndarray  # (k, 3) its velocity
    error_deg: np.ndarray  # (k,) pointing error the slave computes (NaN: no head known)
    following: np.ndarray  # (k,) bool
    enabled: np.ndarray  # (k,) bool: every drive in OPERATION ENABLED

    def summary(self) -> dict:
        return summarize_camera_head(self.t_s, self.head_rad, self.camera_rad, self.target_velocity_rad_s,
                                     self.error_deg, self.following, self.enabled)


class LookAround:
    """The chain of the module docstring for `motion`, with the head's and tracker's configs (their buses and
    addresses are replaced by in-process ones)."""

    def __init__(self, motion: HeadMotion, camera_head: CameraHeadConfig, hmd: HmdConfig, *, period_ns: int = 1_000_000,
                 delay_cycles: int = 1, loss_probability: float = 0.0, policy: LossPolicy = LossPolicy(),
                 seed: int = 0, substeps: int = 10):
        self.motion = motion
        self.period_ns = period_ns
        head = replace(camera_head, interface="virtual", channel=f"teleop-look-around-{next(_channels)}")
        self.hmd_cfg = replace(hmd, tracker_host="127.0.0.1")
        self.sim = CameraHeadSim(head, period_ns, np.radians(CAMERA_START_DEG), substeps=substeps)
        self.drives = CameraHeadDrives(head, period_ns)
        self.core = CameraHeadCore(head.limits, period_ns)
        self.hmd = HmdTracker(self.hmd_cfg)
        self._rng = np.random.default_rng(seed)
        self.link = MemoryLink(delay_cycles, loss_probability, self._rng)
        self.master_link = LinkSession(TYPE_COMMAND, TYPE_FEEDBACK)
        self.slave_link = LinkSession(TYPE_FEEDBACK, TYPE_COMMAND)
        self.freshness = policy.freshness(period_ns)
        self._t_ns = 0
        self._configured = False

    def _idle(self) -> None:
        self._t_ns += self.period_ns
        self.sim.step(self._t_ns)

    def close(self) -> None:
        self.drives.close()
        self.sim.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def run(self, n_cycles: int, progress=None) -> LookAroundRecord:
        """n_cycles control cycles from the engage-ready start; progress(done, total) now and then."""
        if not self._configured:
            self.drives.configure(self._idle)  # SDO set-up, the simulated drives stepped on the virtual clock
            self.drives.activate()
            self._configured = True
        T = self.period_ns
        t0 = self._t_ns + T
        tracker = HmdTrackerSim(self.motion, self.hmd_cfg.rate_hz, start_ns=t0)
        rec = LookAroundRecord(np.zeros(n_cycles), np.zeros((n_cycles, 3)), np.zeros((n_cycles, 3)),
                               np.zeros((n_cycles, 3)), np.zeros((n_cycles, 3)), np.full(n_cycles, math.nan), np.zeros(n_cycles, dtype=bool),
                               np.zeros(n_cycles, dtype=bool))
        command = None
        pan_near = 0.0
        for k in range(n_cycles):
            t = t0 + k * T
            t_s = k * T * 1e-9
            # master: tracker -> head orientation -> command packet
            for datagram in tracker.step(t):
                self.hmd.receive(datagram, "127.0.0.1", t)
            head = self.hmd.reading(t)
            engage = t_s >= ENGAGE_AT_S
            self.link.send(k, bytes(self.master_link.encode_command(
                t, 0, _P_HANDLE, _Q_HANDLE, _ZERO3, _ZERO3, None, engage, head.quat_head)))
            # slave: the newest valid command, its freshness, the camera head's cycle
            data = self.link.receive(k)
            packet = self.slave_link.receive(data, t) if data is not None else None
            if packet is not None:
                command = packet.payload
            if self.freshness.update(self.slave_link.end_cycle()) == LOST:
                command = None
            reading = self.drives.read(t)
            if reading.fault:
                raise SimulationError(f"camera head at t = {t_s:.3f} s: {reading.fault}")
            quat_head = command.quat_head if command is not None else None
            out = self.core.step(t, reading.q_rad, reading.enabled, quat_head, command is not None and command.engage)
            self.drives.write(t, out.target_rad)
            self.sim.step(t)
            truth = self.motion.orientation(t_s)
            rec.t_s[k] = t_s
            rec.head_rad[k] = head_angles(truth, pan_near)
            pan_near = rec.head_rad[k, 0]
            rec.camera_rad[k] = reading.q_rad
            rec.target_rad[k] = out.target_rad
            rec.target_velocity_rad_s[k] = out.velocity_rad_s
            rec.error_deg[k] = out.error_deg
            rec.following[k] = out.following
            rec.enabled[k] = reading.enabled
            if progress is not None and k % 500 == 0:
                progress(k, n_cycles)
        self._t_ns = t0 + (n_cycles - 1) * T
        return rec
