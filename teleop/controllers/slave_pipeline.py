"""The slave's whole per-cycle control, one object: what the real-time node and the lockstep simulation wrap.

One cycle (DESIGN.md section 3, step 4):
  forward kinematics at the measured q: tool pose, psi, the sensor frame
  measured wrench (JR3, sensor frame) -> world frame at the tool point
  clutch: master pose -> desired tool pose (offsets captured at engage; held while disengaged)
  passivity (passivity_slave.py): the position channel's observer; with the layer on, the commanded motion
    yields where the link's energy would go negative, and the drift this leaves is pulled back
  impedance (8)-(15): desired -> compliant frame
  configuration control: Newton on x_E = [compliant pose, psi_d], warm-started at the last q_d
  safety: q_d clipped to the joint limits and rate limited; a joint further from q_d than
    stiffness_control.max_joint_error_rad is a fault (the law lost the arm: a drive's following-error window)
  stiffness control (16)-(17) with gravity, Coriolis and inertia compensation -> tau; torque and current limits
The feedback for the master is the measured wrench at the tool, rotated into the master's base frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from teleop.controllers.configuration_control import ConfigurationControl
from teleop.controllers.engagement import Clutch
from teleop.controllers.impedance import PositionBasedImpedance
from teleop.controllers.messages import CommandMessage
from teleop.controllers.passivity_slave import SlavePassivity
from teleop.controllers.psi_reference import PsiReference
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.safety import CycleShaping, require_all_finite
from teleop.controllers.slave_kinematics import SlaveKinematics
from teleop.controllers.slave_params import SlaveConfig
from teleop.controllers.stiffness_control import StiffnessController
from teleop.controllers.wrench import rotate_wrench, sensor_wrench_to_world

POSITION_TOLERANCE_RAD = 0.05  # measured q may exceed its configured limits by this before it is refused
_STATE_NAMES = ("dq", "wrench")
_INPUT_NAMES = _STATE_NAMES + ("command position", "command orientation")


@dataclass(slots=True)
class SlaveOutput:
    """Everything one slave cycle produces. Arrays are fresh each cycle (safe to keep)."""

    current_a: np.ndarray  # (7,) motor current setpoints
    torque_nm: np.ndarray  # (7,) joint torques after shaping
    q_d_rad: np.ndarray  # (7,) joint reference from configuration control
    p_tool_m: np.ndarray  # (3,) measured tool position, slave base frame
    quat_tool: np.ndarray  # (4,) measured tool orientation
    psi_rad: float  # measured swivel angle
    p_desired_m: np.ndarray  # (3,) desired tool position (from the clutch)
    quat_desired: np.ndarray  # (4,)
    p_compliant_m: np.ndarray  # (3,) compliant tool position (impedance output)
    quat_compliant: np.ndarray  # (4,)
    psi_desired_rad: float
    wrench_tool_world: np.ndarray  # (6,) tool on environment, slave base frame, tool point
    wrench_feedback: np.ndarray  # (6,) the same in the master's base frame: h_r for the master
    ik_converged: bool
    clipped: int  # bits 0-6 reference clipped, 7-13 torque clipped, 14-20 current clipped


class SlavePipeline:
    """Clutch + impedance + configuration control + stiffness control + safety. Real-time safe, one owner."""

    def __init__(self, cfg: SlaveConfig, model: RobotModel):
        self.cfg = cfg
        self.model = model
        self.dt = cfg.loop.period_ns * 1e-9
        self.kinematics = SlaveKinematics(model, cfg.swivel)
        self.configuration_control = ConfigurationControl(self.kinematics, cfg.configuration_control)
        self.impedance = PositionBasedImpedance(cfg.impedance, self.dt)
        self.stiffness = StiffnessController(cfg.stiffness_control, model)
        self.clutch = Clutch(cfg.engagement)
        sw = cfg.swivel
        self.psi_reference = PsiReference(sw.follow_bandwidth_hz, sw.max_rate_rad_s, sw.max_acceleration_rad_s2, self.dt)
        self.R_master_slave = self.clutch.R_sm.T.copy()
        # the usual bases share their axes: the feedback is then the measured wrench itself (a copy), not a product
        self._feedback_rotated = not np.array_equal(self.R_master_slave, np.eye(3))
        self.passivity = SlavePassivity(cfg.passivity, self.dt, self.clutch.R_sm, self.clutch.scale)
        sensor = model.placement("sensor")  # follows each kinematics update (RobotModel.placement)
        self._R_world_sensor, self._p_world_sensor = sensor.rotation, sensor.translation
        self._names = tuple(j.name for j in model.joints)
        self._shaping = CycleShaping(model.limits, self.dt, POSITION_TOLERANCE_RAD, self._names)
        self._max_joint_error = cfg.stiffness_control.max_joint_error_rad
        self._per_dt = np.full(model.n, 1.0 / self.dt)  # an array times an array costs less than times a float
        self.reset(self.home_q())

    def home_q(self) -> np.ndarray:
        """The configured working pose, or the middle of every joint range."""
        if self.cfg.robot.home_q_rad is not None:
            return np.array(self.cfg.robot.home_q_rad)
        return 0.5 * (self.model.limits.position_min_rad + self.model.limits.position_max_rad)

    def reset(self, q_measured: np.ndarray) -> None:
        """Hold the measured pose: reference = measured q, clutch holding the measured tool pose and psi."""
        q = np.array(q_measured, dtype=float)
        p, quat_tool, psi = self.kinematics.forward(q)
        self.clutch.hold(p, quat_tool)
        self.passivity.reset()
        self.impedance.reset()
        self.psi_hold = psi
        self.q_d = q.copy()
        self.dq_d = np.zeros(self.model.n)
        self.tau = self.model.gravity_torque(q)  # the torque a held arm already carries: no slew at start

    def step(self, q: np.ndarray, dq: np.ndarray, wrench_sensor: np.ndarray,
             command: CommandMessage | None, damping_n_m_s_per_rad: float = 0.0,
             periods: int = 1) -> SlaveOutput:
        """One control period.

        q [rad], dq [rad/s] (7,): measured joints. wrench_sensor (6,): the wrench the tool applies to the
        environment, JR3 frame (as the driver reports it, tool gravity removed). command: the newest valid
        command from the master (its pose, psi and engage flag are read), or None (no valid command: hold the desired pose; the next engage flag
        re-anchors the clutch). damping_n_m_s_per_rad: joint damping added to the law (the link-loss
        reaction's, 0 normally). periods: control periods since the last step (1; more after missed deadlines, when
        the command has moved on by as many of the master's periods): the joint reference's velocity and
        acceleration are differenced over them, not over one. Raises UnsafeCommand on non-finite input, a
        measured q outside its limits, or a joint further than stiffness_control.max_joint_error_rad from q_d.
        """
        shaping = self._shaping
        shaping.require_measured("q", q)
        if command is None:
            require_all_finite(_STATE_NAMES, dq, wrench_sensor)
        else:  # the command's pose too: one reduction over all the inputs
            require_all_finite(_INPUT_NAMES, dq, wrench_sensor, command.p_master_m, command.quat_master)
        # one pass at the measured q: tool pose, psi and the tool rows of the Jacobian of Salisbury's law
        p_tool, quat_tool, psi, jacobian_tool_q = self.kinematics.forward_with_tool_jacobian(q)
        wrench = sensor_wrench_to_world(self._R_world_sensor, self._p_world_sensor - p_tool, wrench_sensor)

        if command is None:
            p_des, quat_des = self.clutch.update(False, self.clutch.p_hold, self.clutch.quat_hold)
        else:
            if command.engage and not self.clutch.engaged:
                self.psi_hold = psi  # engaging starts from the arm's own psi, as the clutch from its pose
                self.psi_reference.reset(psi)
                # anchor at the pose the slave is commanded to: engaging does not jump by the drift
                self.clutch.hold(*self.passivity.fold(self.clutch.p_hold, self.clutch.quat_hold))
            p_des, quat_des = self.clutch.update(command.engage, command.p_master_m, command.quat_master)
            if command.engage:
                if command.psi_rad is not None:  # the operator's psi, approached smoothly (psi_reference.py)
                    self.psi_hold = self.psi_reference.step(float(command.psi_rad))
                else:  # none (any more): hold where the target is, at rest
                    self.psi_reference.reset(self.psi_hold)
        # the layer and the impedance on floats: the commanded pose between them is never an array
        wrench_floats = wrench.tolist()
        p_cmd, quat_cmd = self.passivity.step_floats(p_des.tolist(), quat_des.tolist(), wrench_floats,
                                                     self.clutch.engaged)
        p_c, quat_c = self.impedance.step_floats(p_cmd, quat_cmd, wrench_floats)

        ik = self.configuration_control.step(self.q_d, p_c, quat_c, self.psi_hold)
        p_c, quat_c = np.array(p_c), np.array(quat_c)
        q_d, clipped_ref = shaping.joint_reference(ik.q, self.q_d)
        shaping.require_following(q_d, q, self._max_joint_error)  # a law that lost the arm stops it here
        per_dt = self._per_dt if periods == 1 else self._per_dt / periods
        dq_d = (q_d - self.q_d) * per_dt
        ddq_d = (dq_d - self.dq_d) * per_dt
        self.q_d, self.dq_d = q_d, dq_d

        # K_j = J^T K_k J with the tool rows of J at the measured q (stiffness_control.py says why not at q_d);
        # the psi row, dpsi/dq, from the IK's evaluation at the previous q_d (sub-milliradian away)
        jacobian = ik.jacobian  # a fresh copy per step (IKResult)
        jacobian[:6] = jacobian_tool_q
        tau = self.stiffness.torque(jacobian, q, dq, q_d, dq_d, ddq_d)
        if damping_n_m_s_per_rad:
            tau = tau - damping_n_m_s_per_rad * dq
        tau, current, clipped_tau, clipped_cur = shaping.torque(tau, self.tau)
        self.tau = tau
        return SlaveOutput(
            current_a=current,
            torque_nm=tau,
            q_d_rad=q_d,
            p_tool_m=p_tool,
            quat_tool=quat_tool,
            psi_rad=psi,
            p_desired_m=p_des,
            quat_desired=quat_des,
            p_compliant_m=p_c,
            quat_compliant=quat_c,
            psi_desired_rad=self.psi_hold,
            wrench_tool_world=wrench,
            wrench_feedback=rotate_wrench(self.R_master_slave, wrench) if self._feedback_rotated else wrench.copy(),
            ik_converged=ik.converged,
            clipped=clipped_ref | (clipped_tau << 7) | (clipped_cur << 14),
        )

    def measured(self, q: np.ndarray, wrench_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """(p_tool_m (3,), quat_tool (4,), psi_rad, wrench_tool_world (6,)) at the measured q: the step's first
        stage alone, for a cycle without control (the safe state's telemetry and message)."""
        p_tool, quat_tool, psi = self.kinematics.forward(q)
        wrench = sensor_wrench_to_world(self._R_world_sensor, self._p_world_sensor - p_tool, wrench_sensor)
        return p_tool, quat_tool, psi, wrench

    def pinocchio_floor_call(self, q: np.ndarray, dq: np.ndarray):
        """A callable making the Pinocchio calls of one step: the tool Jacobian at q, Jacobians per IK iteration,
        RNEA."""
        model, data = self.model.model, self.model.data
        kin = self.kinematics
        frames = (kin._tool, kin._elbow, kin._wrist)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        passes = self.cfg.configuration_control.iterations_per_cycle
        zero = np.zeros(self.model.n)

        def call():
            pin.computeJointJacobians(model, data, q)  # at the measured q: pose and the tool's Jacobian
            pin.updateFramePlacements(model, data)
            pin.SE3ToXYZQUAT(data.oMf[frames[0]])
            pin.getFrameJacobian(model, data, frames[0], lwa)
            for _ in range(passes):
                pin.computeJointJacobians(model, data, q)
                pin.updateFramePlacements(model, data)
                pin.SE3ToXYZQUAT(data.oMf[frames[0]])
                for f in frames:
                    pin.getFrameJacobian(model, data, f, lwa)
            pin.rnea(model, data, q, dq, zero)

        return call
