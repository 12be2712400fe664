"""Parameters of the slave (7-DoF arm) control laws, as loaded from the slave's TOML config."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from teleop.controllers.link_loss import LossPolicy
from teleop.controllers.master_params import LoopParams
from teleop.controllers.passivity_params import PassivityParams
from teleop.controllers.robot_spec import FrameOffset, JointSpec, LockedJoint
from teleop.controllers.safe_state import SlaveSafeStateParams
from teleop.controllers.velocity_estimate import DEFAULT_VELOCITY_CUTOFF_HZ
from teleop.schema import spec

Vec3 = tuple[float, float, float]
Vec7 = tuple[float, float, float, float, float, float, float]


@dataclass(frozen=True, kw_only=True)
class SlaveRobot:
    urdf: str = spec(doc="URDF path, relative to the config file, or package://teleop/models/<file>")
    joints: tuple[JointSpec, ...] = spec(length=7, doc="the seven joints, base to flange")
    shoulder_frame: str = spec(doc="frame at the shoulder centre S")
    elbow_frame: str = spec(doc="frame at the elbow E")
    wrist_frame: str = spec(doc="frame at the wrist centre W")
    sensor_frame: str = spec(doc="frame of the JR3 sensor (the measured wrench's point)")
    tool_frame: str = spec(doc="frame of the tool tip (the controlled pose)")
    home_q_rad: tuple[float, ...] | None = spec(
        None, length=7, doc="a working pose away from singularities (default: the middle of every joint range)")
    locked_joints: tuple[LockedJoint, ...] = spec((), doc="URDF joints held fixed (a gripper's fingers, say)")
    sensor_offset: FrameOffset | None = spec(None, doc="adds sensor_frame to the model at this offset")
    tool_offset: FrameOffset | None = spec(None, doc="adds tool_frame to the model at this offset")

    def __post_init__(self):
        if self.home_q_rad is not None:
            for j, value in zip(self.joints, self.home_q_rad):
                if not j.position_min_rad <= value <= j.position_max_rad:
                    raise ValueError(f"home_q_rad: joint {j.name} = {value:g} rad is outside its range "
                                     f"[{j.position_min_rad:g}, {j.position_max_rad:g}]")


@dataclass(frozen=True, kw_only=True)
class SwivelParams:
    reference_vector: Vec3 = spec((0.0, 0.0, 1.0), doc="psi = 0 where the elbow lies in the plane of S-W and this")
    singular_distance_m: float = spec(0.02, gt=0, doc="elbow offset from S-W below which psi is damped")
    max_rate_rad_s: float = spec(1.5, gt=0, le=50.0, doc="a commanded psi (elbow tracker) is followed at most "
                                                          "this fast, so a step at engage is no jump [rad/s]")
    max_acceleration_rad_s2: float = spec(10.0, gt=0, le=1000.0, doc="and with at most this acceleration "
                                                                     "[rad/s^2]")
    follow_bandwidth_hz: float = spec(4.0, gt=0, le=50.0, doc="bandwidth of the critically damped filter through "
                                                              "which the target follows a commanded psi [Hz]")

    def __post_init__(self):
        if sum(c * c for c in self.reference_vector) < 1e-18:
            raise ValueError(f"reference_vector = {list(self.reference_vector)}: must be a non-zero vector")


@dataclass(frozen=True, kw_only=True)
class ImpedanceParams:
    """Position-based impedance (8)-(15) at the tool, world frame, per axis."""

    mass_kg: Vec3 = spec((2.0, 2.0, 2.0), gt=0)
    inertia_kg_m2: Vec3 = spec((0.02, 0.02, 0.02), gt=0)
    damping_n_s_per_m: Vec3 = spec((500.0, 500.0, 500.0), gt=0)
    damping_n_m_s_per_rad: Vec3 = spec((2.0, 2.0, 2.0), gt=0)
    stiffness_n_per_m: Vec3 = spec((2000.0, 2000.0, 2000.0), ge=0)
    stiffness_n_m_per_rad: Vec3 = spec((50.0, 50.0, 50.0), ge=0, doc="K'_o of (10)")
    # the spring's restoring moment peaks at 90 deg (K'_o sin(theta) about a principal axis): beyond it a
    # moment above K'_o has no equilibrium and would spin the compliant frame without end
    rotation_limit_rad: float = spec(
        math.pi / 2, gt=0, le=math.pi / 2, doc="largest angle of the compliant rotation Q_dc; it is held there")


@dataclass(frozen=True, kw_only=True)
class StiffnessControlParams:
    """Salisbury's K_j = J^T K_k J, D_j = J^T D_k J (16)-(17) over x_E = [p, orientation, psi]."""

    stiffness: Vec7 = spec(
        (4000.0, 4000.0, 4000.0, 150.0, 150.0, 150.0, 20.0), ge=0,
        doc="K_k diagonal: [N/m]x3, [N m/rad]x3, psi [N m/rad]",
    )
    damping: Vec7 = spec(
        (80.0, 80.0, 80.0, 3.0, 3.0, 3.0, 1.0), ge=0,
        doc="D_k diagonal: [N s/m]x3, [N m s/rad]x3, psi [N m s/rad]",
    )
    friction_compensation: float = spec(1.0, ge=0, le=1, doc="fraction of the configured friction fed forward")
    velocity_cutoff_hz: float = spec(DEFAULT_VELOCITY_CUTOFF_HZ, gt=0,
                                     doc="cut-off of the joint velocity estimate q' (filtered encoder difference) [Hz]")
    max_joint_error_rad: float = spec(
        0.5, gt=0, le=3.2, doc="a joint further than this from its reference q_d is a fault (the following-error "
                               "window of a drive): the law lost the arm; the lockstep scenarios stay within 0.015, "
                               "a light wrist swung 0.3-0.4 rad off it through a machine's 50 ms stalls")


@dataclass(frozen=True, kw_only=True)
class ConfigurationControlParams:
    """Newton on x_E = [y, psi] with the 7x7 augmented Jacobian, damped near algorithmic singularities."""

    iterations_per_cycle: int = spec(1, ge=1, le=20, doc="Newton iterations per control cycle")
    tolerance_m: float = spec(1e-7, gt=0)
    tolerance_rad: float = spec(1e-7, gt=0)
    max_step_rad: float = spec(0.2, gt=0, doc="largest joint change of one Newton step")
    damping_max: float = spec(0.05, ge=0, doc="largest damping lambda of the least-squares step")
    singular_value_threshold: float = spec(0.02, gt=0, doc="sigma_min below which damping grows")


@dataclass(frozen=True, kw_only=True)
class EngagementParams:
    position_scale: float = spec(1.0, gt=0, le=10, doc="slave displacement per master displacement")
    rotation_slave_master: Vec3 = spec((0.0, 0.0, 0.0), doc="rotation vector [rad] of the master base in the slave base")


@dataclass(frozen=True, kw_only=True)
class SlaveConfig:
    robot: SlaveRobot
    swivel: SwivelParams = field(default_factory=SwivelParams)
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)
    stiffness_control: StiffnessControlParams = field(default_factory=StiffnessControlParams)
    configuration_control: ConfigurationControlParams = field(default_factory=ConfigurationControlParams)
    engagement: EngagementParams = field(default_factory=EngagementParams)
    loop: LoopParams = field(default_factory=LoopParams)
    link_loss: LossPolicy = field(default_factory=LossPolicy)
    safe_state: SlaveSafeStateParams = field(default_factory=SlaveSafeStateParams)
    passivity: PassivityParams = field(default_factory=PassivityParams)
