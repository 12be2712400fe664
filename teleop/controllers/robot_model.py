"""A robot loaded from URDF with Pinocchio, its joints ordered and its frames named by config."""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from teleop.controllers.robot_spec import JointSpec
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

    def __init__(self, urdf_path: Path, joints: tuple[JointSpec, ...], frame_names: dict[str, str]):
        self.urdf_path = Path(urdf_path)
        try:
            self.model = pin.buildModelFromUrdf(str(self.urdf_path))
        except Exception as exc:  # pinocchio raises plain ValueError/RuntimeError on malformed files
            raise ModelError(f"{self.urdf_path}: cannot be parsed as URDF: {exc}") from None
        urdf_joints = [self.model.names[i] for i in range(1, self.model.njoints)]
        configured = [j.name for j in joints]
        if urdf_joints != configured:
            raise ModelError(
                f"{self.urdf_path}: the URDF's movable joints are {urdf_joints}, the config names {configured}; "
                "they must be the same joints in the same (base to tip) order"
            )
        for i in range(1, self.model.njoints):
            if self.model.joints[i].nq != 1 or self.model.joints[i].nv != 1:
                raise ModelError(f"{self.urdf_path}: joint {self.model.names[i]} is not a 1-DoF revolute joint")
        self.joints = tuple(joints)
        self.n = self.model.nv
        # reflected rotor inertia N^2 J_rotor of each drive: part of M(q) for every law that compensates it
        self.model.armature = np.array([j.gear_ratio**2 * j.rotor_inertia_kg_m2 for j in self.joints])
        self.data = self.model.createData()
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
