"""The slave's camera head (`[hardware.camera_head]`): three CiA 402 drives in cyclic synchronous position mode
(pan, tilt, roll) on a CAN bus of their own, their joints, and the limits of the trajectory that follows the
operator's head (teleop/controllers/camera_head.py).

The camera head has its own bus and its own SYNC because its cycle is not the arm's: a CSP drive's RPDO
(controlword + target position, 6 bytes) and TPDO (6 bytes) are 2 x 115 bits worst case, so three drives at
1 kHz would fill 74.5 % of a 1 Mbit/s bus, more than MAX_BUS_LOAD. The head runs every cycle_divider-th
control cycle (default 2: 500 Hz, 37 % of the bus), ample for a camera that the eye watches at 60-90 Hz, and
its drives interpolate between targets as CSP drives do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from teleop.controllers.camera_head import AXES, CameraHeadLimits
from teleop.controllers.robot_spec import JointSpec
from teleop.drivers.bus_load import HEARTBEAT_BYTES, SYNC_BYTES, frame_bits_worst
from teleop.schema import spec


def _joint(name: str, limit_rad: float, torque_nm: float) -> JointSpec:
    return JointSpec(name=name, gear_ratio=100.0, torque_constant_nm_per_a=0.025, current_limit_a=4.0,
                     torque_limit_nm=torque_nm, torque_rate_limit_nm_per_s=1.0e4, velocity_limit_rad_s=12.0,
                     position_min_rad=-limit_rad, position_max_rad=limit_rad, rotor_inertia_kg_m2=1.0e-7,
                     coulomb_friction_nm=0.05, viscous_friction_nm_s_per_rad=0.02, encoder_counts_per_motor_rev=4096)


DEFAULT_JOINTS = (_joint("pan", 3.0, 8.0), _joint("tilt", 1.2, 6.0), _joint("roll", 0.7, 4.0))


@dataclass(frozen=True, kw_only=True)
class CameraHeadConfig:
    """The camera head's bus, drives, joints and trajectory limits."""

    interface: str = spec(doc="python-can interface of the camera head's own bus (socketcan, virtual, ...)")
    channel: str = spec(doc="python-can channel of that bus (can3, a virtual channel name, ...)")
    bitrate: int = spec(1_000_000, ge=10_000, le=1_000_000, doc="classic CAN bit rate [bit/s]")
    node_id: tuple[int, ...] = spec((1, 2, 3), length=3, ge=1, le=126, doc="node ids of the pan, tilt and roll "
                                                                            "drives")
    cycle_divider: int = spec(2, ge=1, le=100, doc="the head's CAN cycle (RPDOs + SYNC) every this many control "
                                                   "cycles")
    heartbeat_ms: int = spec(100, ge=1, le=65535, doc="each drive's heartbeat producer period 0x1017 [ms]")
    host_heartbeat_ms: int = spec(20, ge=1, le=65535, doc="the host's heartbeat on the head's bus [ms]")
    host_heartbeat_timeout_ms: int = spec(100, ge=1, le=65535, doc="each drive's consumer time for the host [ms]")
    position_timeout_ms: int = spec(50, ge=2, le=10_000, doc="a drive without a new position for this long is a "
                                                             "fault of the camera head [ms]")
    urdf: str = spec("package://teleop/models/camera_head.urdf", doc="the head's model (for its simulator)")
    joints: tuple[JointSpec, ...] = spec(DEFAULT_JOINTS, length=3, doc="the pan, tilt and roll joints, in order")
    limits: CameraHeadLimits = spec(CameraHeadLimits(), doc="the trajectory's joint, velocity and acceleration "
                                                            "limits")

    def __post_init__(self):
        names = tuple(j.name for j in self.joints)
        if names != AXES:
            raise ValueError(f"joints: names {list(names)}, expected {list(AXES)} in that order")
        if len(set(self.node_id)) != 3:
            raise ValueError(f"node_id = {list(self.node_id)}: two drives share a node id")
        if self.host_heartbeat_timeout_ms <= self.host_heartbeat_ms:
            raise ValueError(f"host_heartbeat_timeout_ms = {self.host_heartbeat_timeout_ms}: allowed > "
                             f"host_heartbeat_ms = {self.host_heartbeat_ms}")
        for i, (axis, j) in enumerate(zip(AXES, self.joints)):
            lo, hi = math.radians(self.limits.lower_deg[i]), math.radians(self.limits.upper_deg[i])
            if lo < j.position_min_rad or hi > j.position_max_rad:
                raise ValueError(f"limits: {axis} [{self.limits.lower_deg[i]:g}, {self.limits.upper_deg[i]:g}] deg "
                                 f"reaches beyond the joint's [{math.degrees(j.position_min_rad):.1f}, "
                                 f"{math.degrees(j.position_max_rad):.1f}] deg; allowed within it")
            if math.radians(self.limits.velocity_deg_s[i]) > j.velocity_limit_rad_s:
                raise ValueError(f"limits.velocity_deg_s = {list(self.limits.velocity_deg_s)}: {axis} above the "
                                 f"joint's {math.degrees(j.velocity_limit_rad_s):.0f} deg/s")

    def drive_names(self) -> tuple[str, ...]:
        """The drives' names (in faults, fault lines and counters): camera_pan, camera_tilt, camera_roll."""
        return tuple(f"camera_{j.name}" for j in self.joints)

    def counts_per_rad(self) -> tuple[float, ...]:
        """Encoder counts per joint radian of each drive (CSP targets and position actual are in counts)."""
        return tuple(j.counts_per_joint_rev / (2.0 * math.pi) for j in self.joints)

    def bus_load_worst(self, period_ns: int) -> float:
        """Worst-case share of the head's bus: per head cycle a SYNC and per drive an RPDO and a TPDO (6 bytes
        each), plus the heartbeats."""
        cycles_per_s = 1e9 / (period_ns * self.cycle_divider)
        bits = cycles_per_s * (frame_bits_worst(SYNC_BYTES) + 3 * 2 * frame_bits_worst(6))
        bits += (1000.0 / self.host_heartbeat_ms + 3 * 1000.0 / self.heartbeat_ms) * frame_bits_worst(HEARTBEAT_BYTES)
        return bits / self.bitrate
