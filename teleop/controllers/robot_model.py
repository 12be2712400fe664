"""A robot loaded from URDF with Pinocchio, its joints ordered and its frames named by config."""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from teleop.controllers.robot_spec import FrameOffset, JointSpec, LockedJoint
from teleop.controllers.urdf_checks import check_link_inertias, compare_joint_limits
from teleop.errors import ModelError

PACKAGE_PREFIX = "package://"


def resolve_urdf_path(urdf: str, base_dir: Path | None = None) -> Path:
    """`package://teleop/models/x.urdf` -> the shipped file; a relative path -> relative to base_dir."""
    if urdf.startswith(PACKAGE_PREFIX):
        package, _, rest = urdf[len(PACKAGE_PREFIX):].partition("/")
        path = Path(str(importlib.resources.files(package))) / rest
    else:
        path = Path(urdf)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
    if not path.is_file():
        raise ModelError(f"URDF {urdf!r} not found (looked at {path})")
    return path


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class LimitVectors:
    """Per-joint limits as read-only arrays, shape (n,), in joint order."""

    position_min_rad: np.ndarray
    position_max_rad: np.ndarray
    velocity_rad_s: np.ndarray
    torque_nm: np.ndarray
    torque_rate_nm_per_s: np.ndarray
    current_a: np.ndarray
    torque_per_amp_nm: np.ndarray
    amp_per_torque_nm: np.ndarray  # 1 / torque_per_amp_nm [A/(N m)]

    @classmethod
    def from_joints(cls, joints: tuple[JointSpec, ...]) -> "LimitVectors":
        def vec(attr):
            a = np.array([getattr(j, attr) for j in joints], dtype=float)
            a.setflags(write=False)
            return a

        return cls(
            vec("position_min_rad"),
            vec("position_max_rad"),
            vec("velocity_limit_rad_s"),
            vec("torque_limit_nm"),
            vec("torque_rate_limit_nm_per_s"),
            vec("current_limit_a"),
            vec("torque_per_amp_nm"),
            _read_only(1.0 / vec("torque_per_amp_nm")),
        )


class RobotModel:
    """Pinocchio model + data of a serial robot whose configured joints are exactly its URDF's movable joints.

    q index i is the i-th configured joint; the URDF's joint order must match (a serial chain from the base).
    `frame_id(name)` maps the configured frame names to Pinocchio frame ids once, at load.
    Not thread-safe: `data` is scratch space of the one loop that owns this object.
    """

    def __init__(self, urdf_path: Path, joints: tuple[JointSpec, ...], frame_names: dict[str, str],
                 locked: tuple[LockedJoint, ...] = (), added_frames: dict[str, FrameOffset] | None = None):
        """Refuses (ModelError) a URDF with a physically impossible link inertia, joints that differ from the
        configured ones (after locking `locked`), config limits outside the URDF's, and missing frames.
        `added_frames` maps a new frame's name to its offset from a URDF frame. `warnings` lists what was
        resolved silently before (config limits narrower than the URDF's)."""
        self.urdf_path = Path(urdf_path)
        try:
            urdf_xml = self.urdf_path.read_text()
        except OSError as exc:
            raise ModelError(f"{self.urdf_path}: cannot be read: {exc}") from None
        except UnicodeDecodeError:
            raise ModelError(f"{self.urdf_path}: not a URDF text file (not UTF-8)") from None
        check_link_inertias(urdf_xml, str(self.urdf_path))
        try:
            self.model = pin.buildModelFromXML(urdf_xml)
        except Exception as exc:  # pinocchio raises plain ValueError/RuntimeError on malformed files
            raise ModelError(f"{self.urdf_path}: cannot be parsed as URDF: {exc}") from None
        self.model = lock_joints(self.model, locked, str(self.urdf_path))
        urdf_joints = [self.model.names[i] for i in range(1, self.model.njoints)]
        configured = [j.name for j in joints]
        if urdf_joints != configured:
            raise ModelError(f"{self.urdf_path}: {_joint_mismatch(urdf_joints, configured)}")
        for i in range(1, self.model.njoints):
            if self.model.joints[i].nq != 1 or self.model.joints[i].nv != 1:
                raise ModelError(f"{self.urdf_path}: joint {self.model.names[i]} is not a 1-DoF revolute joint")
        self.warnings: tuple[str, ...] = tuple(compare_joint_limits(
            tuple(joints), self.model.lowerPositionLimit, self.model.upperPositionLimit, self.model.velocityLimit,
            self.model.effortLimit, str(self.urdf_path)))
        for name, offset in (added_frames or {}).items():
            _add_frame(self.model, name, offset, str(self.urdf_path))
        self.joints = tuple(joints)
        self.n = self.model.nv
        # reflected rotor inertia N^2 J_rotor of each drive: part of M(q) for every law that compensates it
        self.model.armature = np.array([j.gear_ratio**2 * j.rotor_inertia_kg_m2 for j in self.joints])
        self.data = self.model.createData()
        self._mass_data = None  # mass_matrix's, made at its first call
        self.limits = LimitVectors.from_joints(self.joints)
        self._frame_ids: dict[str, int] = {}
        for role, name in frame_names.items():
            if not self.model.existFrame(name):
                known = [f.name for f in self.model.frames]
                raise ModelError(f"{self.urdf_path}: {role} frame {name!r} is not in the URDF; frames: {known}")
            self._frame_ids[role] = self.model.getFrameId(name)

    def frame_id(self, role: str) -> int:
        """Pinocchio id of the frame configured for `role` ('tool', 'sensor', 'shoulder', ...)."""
        return self._frame_ids[role]

    def placement(self, role: str) -> pin.SE3:
        """The placement (world frame) of the frame configured for `role` in this model's `data`: a reference,
        not a copy, so it and its .rotation / .translation arrays follow every kinematics update on `data`, for
        as long as this model lives. Hot loops keep it rather than index data.oMf every cycle (each accessor
        call costs about a microsecond)."""
        return self.data.oMf[self.frame_id(role)]

    @property
    def total_mass_kg(self) -> float:
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """g(q) [N m], shape (n,)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) [kg m^2] (n, n), symmetric, the drives' reflected rotor inertia included. On scratch data of its
        own: the kinematics a cycle computed in `data` stay as they were."""
        if self._mass_data is None:
            self._mass_data = self.model.createData()
        M = pin.crba(self.model, self._mass_data, np.asarray(q, dtype=float))  # the upper triangle
        return np.triu(M) + np.triu(M, 1).T


def _joint_mismatch(urdf_joints: list[str], configured: list[str]) -> str:
    """One line saying how the URDF's movable joints and the configured joints differ."""
    extra = [n for n in urdf_joints if n not in configured]
    missing = [n for n in configured if n not in urdf_joints]
    if extra and not missing:
        lock = ", ".join(f'{{ name = "{n}", position_rad = 0.0 }}' for n in extra)
        return (f"the URDF has movable joints the config does not list: {extra}; list them in robot.joints or "
                f"lock them with robot.locked_joints = [{lock}]")
    if missing:
        return f"the config names joints that are not movable joints of the URDF: {missing}; its movable joints are {urdf_joints}"
    return (f"the URDF's movable joints are {urdf_joints}, the config names {configured}; "
            "they must be the same joints in the same (base to tip) order")


def lock_joints(model: pin.Model, locked: tuple[LockedJoint, ...], source: str) -> pin.Model:
    """The model with `locked` joints fixed at their positions (Pinocchio's buildReducedModel)."""
    if not locked:
        return model
    q_ref = pin.neutral(model)
    ids = []
    for lj in locked:
        if not model.existJointName(lj.name) or model.getJointId(lj.name) == 0:
            movable = [model.names[i] for i in range(1, model.njoints)]
            raise ModelError(f"{source}: robot.locked_joints: {lj.name!r} is not a movable joint of the URDF; "
                             f"its movable joints are {movable}")
        jid = model.getJointId(lj.name)
        if model.joints[jid].nq != 1:
            raise ModelError(f"{source}: robot.locked_joints: {lj.name!r} is not a 1-DoF joint")
        iq = model.joints[jid].idx_q
        lo, hi = float(model.lowerPositionLimit[iq]), float(model.upperPositionLimit[iq])
        if not lo - 1e-12 <= lj.position_rad <= hi + 1e-12:
            raise ModelError(f"{source}: robot.locked_joints: {lj.name} position_rad = {lj.position_rad:g} is "
                             f"outside the URDF's limits [{lo:g}, {hi:g}]")
        q_ref[iq] = lj.position_rad
        ids.append(jid)
    return pin.buildReducedModel(model, sorted(set(ids)), q_ref)


def _add_frame(model: pin.Model, name: str, offset: FrameOffset, source: str) -> None:
    """Adds operational frame `name` at `offset` from an existing frame (tool and sensor offsets)."""
    if model.existFrame(name):
        raise ModelError(f"{source}: frame {name!r} is in the URDF already; give the offset frame a new name "
                         "(robot.tool_frame / robot.sensor_frame) or drop the offset")
    if not model.existFrame(offset.parent_frame):
        known = [f.name for f in model.frames]
        raise ModelError(f"{source}: parent_frame {offset.parent_frame!r} of frame {name!r} is not in the URDF; "
                         f"frames: {known}")
    parent_id = model.getFrameId(offset.parent_frame)
    parent = model.frames[parent_id]
    rotation = pin.rpy.rpyToMatrix(*offset.rpy_rad)
    placement = parent.placement * pin.SE3(rotation, np.array(offset.xyz_m, dtype=float))
    model.addFrame(pin.Frame(name, parent.parentJoint, parent_id, placement, pin.FrameType.OP_FRAME))
