"""Kinematics of a 7-DoF slave at q: tool pose, elbow swivel angle psi and the 7x7 augmented Jacobian.

Everything is expressed in the world (robot base) frame. The tool Jacobian is Pinocchio's frame Jacobian in
LOCAL_WORLD_ALIGNED form: the twist of the tool frame's origin, linear rows first, world axes. The augmented
Jacobian of the extended task x_E = [p, orientation, psi] (Sec. 3.1 of the paper) appends

    dpsi/dq = g_d (J_E - J_S) + g_w (J_W - J_S)     (1, 7)

with g_d, g_w the closed-form gradients of psi (teleop.controllers.swivel) and J_S, J_E, J_W the
translational Jacobians of the configured shoulder, elbow and wrist frames. Nothing here knows joint indices,
axes or link lengths: the robot is whatever the URDF and the configured frame names say.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from teleop.controllers.models import slave_model
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.slave_params import SlaveConfig, SwivelParams
from teleop.controllers.swivel import swivel_psi, swivel_terms_raw
from teleop.errors import ConfigError, ModelError

TASK_DIM = 7  # x_E = [p (3), orientation (3), psi (1)]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class SlaveState(NamedTuple):
    """The slave's task-space state at one q (world frame). Arrays are owned by this tuple."""

    p_world_tool: np.ndarray  # (3,) tool position [m]
    q_world_tool: np.ndarray  # (4,) tool orientation, unit quaternion [w, x, y, z], w >= 0
    psi: float  # elbow swivel angle [rad], in (-pi, pi]
    jacobian: np.ndarray  # (7, 7): rows 0-2 linear [m/rad], 3-5 angular [1], 6 dpsi/dq [1]
    elbow_offset_m: float  # distance of the elbow from the line S-W
    wrist_offset_m: float  # distance of the wrist from the reference line through S

    @property
    def jacobian_tool(self) -> np.ndarray:
        """(6, 7) tool Jacobian, linear rows then angular rows (a view of `jacobian`)."""
        return self.jacobian[:6]

    @property
    def swivel_distance_m(self) -> float:
        """Distance to the nearer algorithmic singularity of psi [m]."""
        return min(self.elbow_offset_m, self.wrist_offset_m)


class SlaveKinematics:
    """Forward kinematics, frame Jacobians and psi of a 7-DoF arm whose S, E, W frames are named in config.

    Uses the RobotModel's Pinocchio data as scratch space: not thread-safe, one loop owns it.
    Real-time safe: `evaluate` allocates only its small result arrays.
    """

    def __init__(self, robot: RobotModel, swivel: SwivelParams):
        if robot.n != TASK_DIM:
            raise ModelError(
                f"{robot.urdf_path}: configuration control needs exactly {TASK_DIM} joints (x_E = [pose, psi]), "
                f"the model has {robot.n}"
            )
        vx, vy, vz = (float(c) for c in swivel.reference_vector)
        norm = math.sqrt(vx * vx + vy * vy + vz * vz)
        if not norm > 1e-9:
            raise ConfigError(f"swivel.reference_vector = {swivel.reference_vector!r}: must be a non-zero vector")
        self.robot = robot
        self.swivel = swivel
        self.reference_vector = (vx / norm, vy / norm, vz / norm)
        self.singular_distance_m = float(swivel.singular_distance_m)
        self.q_min = robot.limits.position_min_rad
        self.q_max = robot.limits.position_max_rad
        self._model = robot.model
        self._data = robot.data
        self._tool = robot.frame_id("tool")
        self._shoulder = robot.frame_id("shoulder")
        self._elbow = robot.frame_id("elbow")
        self._wrist = robot.frame_id("wrist")
        # a shoulder frame on the fixed base never moves: keep its position, skip its (zero) Jacobian
        self._shoulder_fixed = self._model.frames[self._shoulder].parentJoint == 0
        if self._shoulder_fixed:
            pin.framesForwardKinematics(self._model, self._data, pin.neutral(self._model))
            self._p_shoulder = tuple(self._data.oMf[self._shoulder].translation.tolist())
        # placements that follow every kinematics update (RobotModel.placement): no accessor call per cycle
        self._tool_placement = robot.placement("tool")
        self._p_elbow = robot.placement("elbow").translation
        self._p_wrist = robot.placement("wrist").translation
        self._p_shoulder_moving = None if self._shoulder_fixed else robot.placement("shoulder").translation
        # scratch: the translational Jacobians of E, W (and S) stacked, so that dpsi/dq is one product
        self._point_jacobians = np.zeros((6 if self._shoulder_fixed else 9, TASK_DIM))

    @classmethod
    def from_config(cls, cfg: SlaveConfig) -> "SlaveKinematics":
        """Loads the configured URDF (teleop.controllers.models.slave_model) and its swivel parameters."""
        return cls(slave_model(cfg), cfg.swivel)

    @property
    def n(self) -> int:
        """Number of joints (= task dimension, 7)."""
        return TASK_DIM

    def evaluate(self, q: np.ndarray) -> SlaveState:
        """Tool pose, psi and the (7, 7) augmented Jacobian at q [rad], shape (7,), in one FK pass."""
        return SlaveState(*self.evaluate_raw(q))

    def evaluate_raw(self, q: np.ndarray) -> tuple:
        """`evaluate` as a plain tuple in SlaveState's field order (saves the named tuple in hot loops)."""
        p, q_tool, psi, jac, elbow_offset, wrist_offset = self.evaluate_floats(q)
        return np.array(p), np.array(q_tool), psi, jac, elbow_offset, wrist_offset

    def evaluate_floats(self, q: np.ndarray) -> tuple:
        """`evaluate_raw` with the tool pose as tuples of floats, (x, y, z) and (w, x, y, z) with w >= 0: for the
        IK, which does its arithmetic on scalars (no arrays made only to be read back)."""
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        p, q_tool = _pose_floats(self._tool_placement)
        (sx, sy, sz), (ex, ey, ez), (wx, wy, wz) = self._points()
        psi, g_d, g_w, elbow_offset, wrist_offset = swivel_terms_raw(
            (ex - sx, ey - sy, ez - sz), (wx - sx, wy - sy, wz - sz), self.reference_vector
        )

        jac = np.empty((TASK_DIM, TASK_DIM))
        jac[:6] = pin.getFrameJacobian(model, data, self._tool, _LWA)
        stacked = self._point_jacobians
        stacked[:3] = pin.getFrameJacobian(model, data, self._elbow, _LWA)[:3]
        stacked[3:6] = pin.getFrameJacobian(model, data, self._wrist, _LWA)[:3]
        if self._shoulder_fixed:
            gradient = g_d + g_w
        else:
            stacked[6:] = pin.getFrameJacobian(model, data, self._shoulder, _LWA)[:3]
            gradient = g_d + g_w + (-g_d[0] - g_w[0], -g_d[1] - g_w[1], -g_d[2] - g_w[2])
        np.dot(np.array(gradient), stacked, out=jac[6])  # g_d (J_E - J_S) + g_w (J_W - J_S)
        return p, q_tool, psi, jac, elbow_offset, wrist_offset

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(p_world_tool (3,) [m], q_world_tool (4,) [w, x, y, z], psi [rad]) at q, without Jacobians."""
        pin.framesForwardKinematics(self._model, self._data, q)
        p_s, p_e, p_w = self._points()
        d = (p_e[0] - p_s[0], p_e[1] - p_s[1], p_e[2] - p_s[2])
        w = (p_w[0] - p_s[0], p_w[1] - p_s[1], p_w[2] - p_s[2])
        p, q_tool = _pose(self._tool_placement)
        return p, q_tool, swivel_psi(d, w, self.reference_vector)

    def forward_with_tool_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """`forward` plus the tool's (6, 7) Jacobian at q (LOCAL_WORLD_ALIGNED: linear, then angular rows), in
        one pass; the psi row of the augmented Jacobian, which needs the swivel gradient, is left out."""
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        p_s, p_e, p_w = self._points()
        d = (p_e[0] - p_s[0], p_e[1] - p_s[1], p_e[2] - p_s[2])
        w = (p_w[0] - p_s[0], p_w[1] - p_s[1], p_w[2] - p_s[2])
        p, q_tool = _pose(self._tool_placement)
        return p, q_tool, swivel_psi(d, w, self.reference_vector), pin.getFrameJacobian(model, data, self._tool, _LWA)

    def points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World positions [m] of the shoulder S, elbow E and wrist W at q, each shape (3,)."""
        pin.framesForwardKinematics(self._model, self._data, q)
        return tuple(np.array(p) for p in self._points())

    def frame_position(self, q: np.ndarray, role: str) -> np.ndarray:
        """World position [m] of the frame configured for `role` ('tool', 'sensor', 'shoulder', ...), (3,)."""
        pin.framesForwardKinematics(self._model, self._data, q)
        return np.array(self._data.oMf[self.robot.frame_id(role)].translation)

    def _points(self):
        p_s = self._p_shoulder if self._shoulder_fixed else self._p_shoulder_moving.tolist()
        return p_s, self._p_elbow.tolist(), self._p_wrist.tolist()


def _pose_floats(placement: pin.SE3) -> tuple[tuple, tuple]:
    """((x, y, z), (w, x, y, z) with w >= 0) of a Pinocchio placement, as floats."""
    x, y, z, qx, qy, qz, qw = pin.SE3ToXYZQUAT(placement).tolist()
    if qw < 0.0:
        return (x, y, z), (-qw, -qx, -qy, -qz)
    return (x, y, z), (qw, qx, qy, qz)


def _pose(placement: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), quaternion [w, x, y, z] with w >= 0) of a Pinocchio placement, copied out of it."""
    p, q = _pose_floats(placement)
    return np.array(p), np.array(q)
