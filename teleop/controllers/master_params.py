"""Parameters of the master (ViSHaRD10) control laws, as loaded from the master's TOML config."""

from __future__ import annotations

from dataclasses import dataclass, field

from teleop.controllers.link_loss import LossPolicy
from teleop.controllers.robot_spec import JointSpec, LockedJoint
from teleop.controllers.safe_state import MasterSafeStateParams
from teleop.schema import spec

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class MasterRobot:
    urdf: str = spec(doc="URDF path, relative to the config file, or package://teleop/models/<file>")
    joints: tuple[JointSpec, ...] = spec(length=10, doc="the ten joints q1..q10, base to handle")
    handle_frame: str = spec("handle", doc="frame at the handle centre P")
    sensor_frame: str = spec("jr3", doc="frame of the handle's JR3 sensor")
    locked_joints: tuple[LockedJoint, ...] = spec((), doc="URDF joints held fixed (not part of the ten)")


@dataclass(frozen=True, kw_only=True)
class AdmittanceParams:
    """Desired dynamics M x'' + D x' = h_ext - h_r, per axis, world frame."""

    mass_kg: Vec3 = spec((3.0, 3.0, 3.0), gt=0, doc="must exceed the operator's hand mass (Sec. 4)")
    inertia_kg_m2: Vec3 = spec((0.04, 0.04, 0.04), gt=0)
    damping_n_s_per_m: Vec3 = spec((6.0, 6.0, 6.0), gt=0)
    damping_n_m_s_per_rad: Vec3 = spec((0.3, 0.3, 0.3), gt=0)


@dataclass(frozen=True, kw_only=True)
class WorkspaceParams:
    """The translational workspace: the inverse function's square |x|,|y| < 2 l, cut to a height, with walls."""

    margin_m: float = spec(0.05, gt=0, lt=0.2, doc="distance of the wall from the singular edge")
    height_m: float = spec(0.6, gt=0, doc="usable height, centred on z = 0 of the inverse function")
    wall_stiffness_n_per_m: float = spec(2.0e4, gt=0)
    wall_damping_n_s_per_m: float = spec(200.0, ge=0)
    approach_deceleration_m_s2: float = spec(
        5.0, gt=0, doc="toward a wall the reference moves only as fast as it can stop at this deceleration")
    approach_speed_m_s: float = spec(0.1, gt=0, doc="the speed at which the reference may reach a wall's plane")


@dataclass(frozen=True, kw_only=True)
class MasterIKParams:
    """Pseudoinverse control (7) of the rotational joints q5*, q8*, q9, q10."""

    orientation_gain_per_s: float = spec(30.0, ge=0, doc="closed-loop correction of the orientation drift")
    nullspace_gain: float = spec(2.0, ge=0, doc="alpha of (7): step along the manipulability gradient")
    manipulability_damping: float = spec(1e-3, gt=0, doc="damping of J_rot^# where m is small")


@dataclass(frozen=True, kw_only=True)
class JointControlParams:
    """Computed torque: tau = M(q) (q_r'' + Kd e' + Kp e) + h(q, q'), Kp = w^2, Kd = 2 zeta w."""

    natural_frequency_rad_s: float = spec(60.0, gt=0)
    damping_ratio: float = spec(1.0, gt=0)
    friction_compensation: float = spec(1.0, ge=0, le=1, doc="fraction of the configured friction fed forward")
    # the reference velocity is noise-free, so the Coulomb term can switch sharply: a wide smoothing band
    # under-compensates the slow motions of a hand at rest, and the handle then lags its reference
    friction_smoothing_rad_s: float = spec(
        1e-3, gt=0, doc="velocity scale v_s of the Coulomb feedforward F_c tanh(q_r' / v_s) [rad/s]")
    # the D gain turns each flicker of an encoder count in q' into a torque step that shakes the handle (felt
    # as a ~250 Hz buzz) unless the estimate is filtered well below 200 Hz; 50 Hz is 5x the 60 rad/s loop
    velocity_cutoff_hz: float = spec(
        50.0, gt=0, doc="cut-off of the joint velocity estimate q' (filtered encoder difference) [Hz]")


@dataclass(frozen=True, kw_only=True)
class LoopParams:
    period_ns: int = spec(1_000_000, ge=100_000, le=10_000_000, doc="control period")


@dataclass(frozen=True, kw_only=True)
class MasterConfig:
    robot: MasterRobot
    admittance: AdmittanceParams = field(default_factory=AdmittanceParams)
    workspace: WorkspaceParams = field(default_factory=WorkspaceParams)
    inverse_kinematics: MasterIKParams = field(default_factory=MasterIKParams)
    joint_control: JointControlParams = field(default_factory=JointControlParams)
    loop: LoopParams = field(default_factory=LoopParams)
    link_loss: LossPolicy = field(default_factory=LossPolicy)
    safe_state: MasterSafeStateParams = field(default_factory=MasterSafeStateParams)
