"""The simulated camera head: its three CSP drives (Cia402DriveSim, the frames of drivers/cia402_codec) on the
head's bus, each drive's position loop, and the head's Pinocchio model as a RobotPlant (models/camera_head.urdf).

step(t_ns), once per control cycle, without sleeping:
1. drains the bus: each frame to the drives; a SYNC samples the plant's encoders and makes each drive apply
   its buffered RPDO (controlword, target position) and answer with TPDO1;
2. time passes for the drives (heartbeats, the consumer watching the host);
3. each enabled drive's position loop (a CSP drive's own cascade, here a PD on the joint with the target's
   velocity as feed-forward, at the control rate, the current held over the plant's sub-steps) gives the motor
   current; a drive not enabled gives none;
4. the plant advances `substeps` sub-steps; what the drives produced goes on the bus.
"""

from __future__ import annotations

from collections.abc import Callable

import can
import numpy as np

from teleop.controllers.robot_model import RobotModel, resolve_urdf_path
from teleop.drivers import can_setup
from teleop.drivers import cia402_codec as co
from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.drivers.can_frames import burst_sender, frame_reader
from teleop.drivers.hardware_config import BusConfig
from teleop.sim_hw.cia402_drive_sim import Cia402DriveSim
from teleop.sim_hw.robot_plant import RobotPlant

POSITION_LOOP_BANDWIDTH_HZ = 25.0
"""The drives' position loop: a camera head's servo is tuned well below its structural modes."""
POSITION_LOOP_DAMPING = 0.9


def camera_head_model(cfg: CameraHeadConfig) -> RobotModel:
    """The head's model with frame role 'cameras' (between the two cameras)."""
    return RobotModel(resolve_urdf_path(cfg.urdf), cfg.joints, {"cameras": "camera_centre"})


class CameraHeadSim:
    """The camera head of `cfg` on its bus (bus_factory: the same factory the host uses), at rest at q0_rad."""

    def __init__(self, cfg: CameraHeadConfig, period_ns: int, q0_rad=(0.0, 0.0, 0.0), substeps: int = 10,
                 bus_factory: Callable[[BusConfig], can.BusABC] | None = None):
        self.cfg = cfg
        self.model = camera_head_model(cfg)
        self.plant = RobotPlant(self.model, np.array(q0_rad, dtype=float))
        self.drives = [Cia402DriveSim(node, j.torque_constant_nm_per_a) for j, node in zip(cfg.joints, cfg.node_id)]
        self._amp_per_nm = np.array([1.0 / j.torque_per_amp_nm for j in cfg.joints])
        self._counts_per_rad = np.array(cfg.counts_per_rad())
        self._period_s = period_ns * 1e-9
        self._substeps = substeps
        # PD gains on each joint's inertia (link + reflected rotor) at q0
        inertia = 1.0 / np.diag(np.linalg.inv(self._mass_matrix(self.plant.q))) + np.array(self.plant.model.armature)
        w = 2.0 * np.pi * POSITION_LOOP_BANDWIDTH_HZ
        self._kp = inertia * w * w
        self._kd = 2.0 * POSITION_LOOP_DAMPING * inertia * w
        self._target = np.array(q0_rad, dtype=float)
        self._target_velocity = np.zeros(3)
        self._last_sync_ns: int | None = None
        self._current = np.zeros(3)
        bus_cfg = BusConfig(name="camera_head", interface=cfg.interface, channel=cfg.channel, bitrate=cfg.bitrate)
        self.bus = (bus_factory or can_setup.open_bus)(bus_cfg)
        self._next_frame = frame_reader(self.bus)
        self._send_burst = burst_sender(self.bus)

    def _mass_matrix(self, q: np.ndarray) -> np.ndarray:
        import pinocchio as pin

        data = self.plant.model.createData()
        return pin.crba(self.plant.model, data, q)

    @property
    def q_rad(self) -> np.ndarray:
        """The head's true joint angles (a copy)."""
        return self.plant.q.copy()

    def step(self, t_ns: int) -> None:
        frame = self._next_frame()
        while frame is not None:
            cid, flags, data = frame
            if not flags:
                if cid == co.COB_SYNC:
                    self._sync(t_ns)
                else:
                    for d in self.drives:
                        d.receive(cid, data, t_ns)
            frame = self._next_frame()
        for d in self.drives:
            d.tick(t_ns)
        q, dq = self.plant.q, self.plant.dq
        for i, d in enumerate(self.drives):
            if d.enabled and d.position_mapped:
                tau = self._kp[i] * (self._target[i] - q[i]) + self._kd[i] * (self._target_velocity[i] - dq[i])
                self._current[i] = tau * self._amp_per_nm[i]
            else:
                self._current[i] = 0.0
        self.plant.step(self._current, self._substeps, self._period_s / self._substeps)
        out = []
        for d in self.drives:
            if d.outbox:
                out.extend(d.outbox)
                d.outbox = []
        if out:
            self._send_burst(out)

    def _sync(self, t_ns: int) -> None:
        counts = self.plant.encoder_counts
        previous = self._target.copy()
        for i, d in enumerate(self.drives):
            d.sync(t_ns, int(counts[i]))
            self._target[i] = d.target_position_counts / self._counts_per_rad[i] if d.enabled else self.plant.q[i]
        if self._last_sync_ns is not None and t_ns > self._last_sync_ns:
            self._target_velocity = (self._target - previous) / ((t_ns - self._last_sync_ns) * 1e-9)
        self._last_sync_ns = t_ns

    def close(self) -> None:
        bus, self.bus = self.bus, None
        if bus is not None:
            bus.shutdown()
