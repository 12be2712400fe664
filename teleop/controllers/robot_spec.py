"""What a robot is, beyond its URDF: joint drive data and the names of the frames the laws use."""

from __future__ import annotations

from dataclasses import dataclass

from teleop.schema import spec


@dataclass(frozen=True, kw_only=True)
class JointSpec:
    """One actuated joint: the motor + harmonic drive behind it and its limits (joint side unless named motor)."""

    name: str = spec(doc="joint name in the URDF")
    gear_ratio: float = spec(gt=0, doc="motor revolutions per joint revolution")
    torque_constant_nm_per_a: float = spec(gt=0, doc="motor torque constant")
    efficiency: float = spec(0.85, gt=0, le=1, doc="gear efficiency, joint torque = N * eta * kt * i")
    current_limit_a: float = spec(gt=0, doc="amplifier current limit")
    torque_limit_nm: float = spec(gt=0, doc="joint torque limit")
    torque_rate_limit_nm_per_s: float = spec(gt=0, doc="joint torque slew limit")
    velocity_limit_rad_s: float = spec(gt=0)
    position_min_rad: float = spec()
    position_max_rad: float = spec()
    rotor_inertia_kg_m2: float = spec(0.0, ge=0, doc="motor rotor inertia (motor side)")
    coulomb_friction_nm: float = spec(0.0, ge=0, doc="joint-side Coulomb friction")
    viscous_friction_nm_s_per_rad: float = spec(0.0, ge=0, doc="joint-side viscous friction")
    encoder_counts_per_motor_rev: int = spec(4096, gt=0)
    has_brake: bool = spec(False, doc="the safe state may disable this joint's amplifier")

    def __post_init__(self):
        if not self.position_min_rad < self.position_max_rad:
            raise ValueError(
                f"position_min_rad = {self.position_min_rad} must be < position_max_rad = {self.position_max_rad}"
                f" (joint {self.name})"
            )
        if self.current_limit_a * self.torque_constant_nm_per_a * self.gear_ratio * self.efficiency < 1e-9:
            raise ValueError(f"current_limit_a: joint {self.name} can produce no torque")

    @property
    def counts_per_joint_rev(self) -> int:
        """Encoder counts per joint revolution (4096 N for the MR encoders)."""
        return int(round(self.encoder_counts_per_motor_rev * self.gear_ratio))

    @property
    def torque_per_amp_nm(self) -> float:
        """Joint torque per motor ampere [N m/A]."""
        return self.gear_ratio * self.efficiency * self.torque_constant_nm_per_a


@dataclass(frozen=True, kw_only=True)
class LockedJoint:
    """A movable URDF joint held at a fixed position (a gripper's finger, say): removed from the model by
    Pinocchio's buildReducedModel, so the URDF need not be edited."""

    name: str = spec(doc="joint name in the URDF")
    position_rad: float = spec(0.0, doc="the position it is locked at (within the URDF's limits)")


@dataclass(frozen=True, kw_only=True)
class FrameOffset:
    """A frame added to the loaded model at a fixed offset from a frame of the URDF (a sensor, a tool)."""

    parent_frame: str = spec(doc="URDF frame (link or joint name) the offset is relative to")
    xyz_m: tuple[float, float, float] = spec((0.0, 0.0, 0.0), doc="origin in the parent frame")
    rpy_rad: tuple[float, float, float] = spec((0.0, 0.0, 0.0), doc="roll, pitch, yaw as in a URDF <origin>")
