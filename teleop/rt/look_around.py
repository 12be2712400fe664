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

import math
from dataclasses import dataclass

import numpy as np

from teleop.controllers.camera_head import head_angles
from teleop.controllers.link_loss import LossPolicy
from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.drivers.hmd_config import HmdConfig
from teleop.link.packets import TYPE_COMMAND, TYPE_FEEDBACK
from teleop.link.session import LinkSession
from teleop.rt.vision_sides import MasterVision, SlaveVision
from teleop.sim_hw.camera_head_metrics import summarize_camera_head
from teleop.sim_hw.head_motion import HeadMotion
from teleop.sim_hw.memory_link import MemoryLink

ENGAGE_AT_S = 0.2
CAMERA_START_DEG = (20.0, -10.0, 5.0)
"""Where the camera head is parked at the start: away from the head's first orientation (straight ahead)."""
_P_HANDLE = np.array([0.0, 0.0, 0.0])
_Q_HANDLE = np.array([1.0, 0.0, 0.0, 0.0])
_ZERO3 = np.zeros(3)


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
    addresses are replaced by in-process ones): the master's and the slave's vision halves (vision_sides.py)
    joined by command packets over the in-memory link."""

    def __init__(self, motion: HeadMotion, camera_head: CameraHeadConfig, hmd: HmdConfig, *, period_ns: int = 1_000_000,
                 delay_cycles: int = 1, loss_probability: float = 0.0, policy: LossPolicy = LossPolicy(),
                 seed: int = 0, substeps: int = 10):
        self.motion = motion
        self.hmd_cfg = hmd
        self.period_ns = period_ns
        self.slave = SlaveVision(camera_head, period_ns, policy, np.radians(CAMERA_START_DEG), substeps)
        self.drives = self.slave.drives
        self.link = MemoryLink(delay_cycles, loss_probability, np.random.default_rng(seed))
        self.master_link = LinkSession(TYPE_COMMAND, TYPE_FEEDBACK)
        self.slave_link = LinkSession(TYPE_FEEDBACK, TYPE_COMMAND)
        self.freshness = self.slave.freshness
        self.master: MasterVision | None = None
        self._configured = False

    @property
    def hmd(self):
        return self.master.hmd

    def close(self) -> None:
        self.slave.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def run(self, n_cycles: int, progress=None) -> LookAroundRecord:
        """n_cycles control cycles from the engage-ready start (the head motion starts again at each run);
        progress(done, total) now and then."""
        if not self._configured:
            self.slave.configure()  # SDO set-up, the simulated drives stepped on the virtual clock
            self._configured = True
        T = self.period_ns
        t0 = self.slave.t_ns + T
        self.master = MasterVision(self.motion, self.hmd_cfg, t0)
        rec = LookAroundRecord(*(np.zeros(n_cycles) for _ in range(1)), *(np.zeros((n_cycles, 3)) for _ in range(4)),
                               np.full(n_cycles, math.nan), np.zeros(n_cycles, dtype=bool),
                               np.zeros(n_cycles, dtype=bool))
        pan_near = 0.0
        for k in range(n_cycles):
            t = t0 + k * T
            t_s = k * T * 1e-9
            # master: tracker -> head orientation -> command packet (the arm holds still)
            quat_head = self.master.step(t)
            self.link.send(k, bytes(self.master_link.encode_command(
                t, 0, _P_HANDLE, _Q_HANDLE, _ZERO3, _ZERO3, None, t_s >= ENGAGE_AT_S, quat_head)))
            # slave: the newest valid command of the cycle, then the camera head's cycle
            data = self.link.receive(k)
            packet = self.slave_link.receive(data, t) if data is not None else None
            self.slave_link.end_cycle()
            cycle = self.slave.step(t, packet.payload if packet is not None else None)
            rec.t_s[k] = t_s
            rec.head_rad[k] = head_angles(self.master.true_orientation(t), pan_near)
            pan_near = rec.head_rad[k, 0]
            rec.camera_rad[k] = cycle.reading.q_rad
            rec.target_rad[k] = cycle.out.target_rad
            rec.target_velocity_rad_s[k] = cycle.out.velocity_rad_s
            rec.error_deg[k] = cycle.out.error_deg
            rec.following[k] = cycle.out.following
            rec.enabled[k] = cycle.reading.enabled
            if progress is not None and k % 500 == 0:
                progress(k, n_cycles)
        return rec
