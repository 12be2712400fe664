"""The master's whole per-cycle control, one object: what the real-time node and the lockstep simulation wrap.

One cycle (DESIGN.md section 3, step 4):
  operator wrench (JR3, sensor frame) -> world frame at the handle centre
  admittance  M x'' + D x' = h_ext - g h_r (+ workspace wall)           -> x_r, x_r'
  partitioned IK: inverse function (4)-(6) for translation, (7) for rotation -> q_r, q_r', q_r''
  reference limits (reference_limits.py): the admittance's speed per axis is limited by the inverse
    function's Jacobian and, toward each wall, by braking at workspace.approach_deceleration_m_s2; a step that would still take a joint past its velocity or position limits, or the
    handle out of the inverse function's domain, is taken only in part (the same fraction of the whole
    step, in task space), so q_r is always the partitioned IK of a handle pose; measured q checked against
    its limits
  computed torque on the Pinocchio model -> tau; torque limits and slew; currents with their limits
g in [0, 1] fades the displayed force (the link layer lowers it on link loss); the passivity layer's
observer sees g h_r and, with the layer on, adds a damper to it where the link's energy would go negative
(passivity_master.py). The pose sent to the slave is
the admittance reference x_r, which is the handle pose under perfect position tracking (the paper's x_m = x_r).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from teleop.controllers.admittance import Admittance
from teleop.controllers.computed_torque import ComputedTorque
from teleop.controllers.master_params import MasterConfig
from teleop.controllers.passivity_master import MasterPassivity
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.reference_limits import ColumnScaledSpeedLimits, step_scale, wall_approach_bounds
from teleop.controllers.rotational_ik import RotationalIK
from teleop.controllers.safety import CycleShaping, require_all_finite, require_finite
from teleop.controllers.vishard10_kinematics import ViSHaRD10Kinematics
from teleop.controllers.wrench import sensor_wrench_to_world

# measured joint positions may exceed the configured limits by this much before the state is refused [rad]
POSITION_TOLERANCE_RAD = 0.05
# the IK input stays this fraction of the wall margin inside the inverse function's singular edges
IK_DOMAIN_FRACTION = 0.8
# a scaled step is mapped again and checked; the inverse function is so nearly linear over one step that the
# second check passes (a step's curvature changes it by ~1e-3 of itself); after this many the reference holds
MAX_STEP_SCALINGS = 4
_INPUT_NAMES = ("dq", "operator wrench", "feedback wrench")
UNBOUNDED3 = np.full(3, np.inf)
UNBOUNDED3.setflags(write=False)


@dataclass(slots=True)
class MasterOutput:
    """Everything one master cycle produces. Arrays are fresh each cycle (safe to keep)."""

    current_a: np.ndarray  # (10,) motor current setpoints
    torque_nm: np.ndarray  # (10,) joint torques after shaping
    q_ref_rad: np.ndarray  # (10,) joint reference
    p_ref_m: np.ndarray  # (3,) handle reference position, master base frame: sent to the slave
    quat_ref: np.ndarray  # (4,) handle reference orientation [w, x, y, z]
    v_ref_m_s: np.ndarray  # (3,) reference linear velocity
    omega_ref_rad_s: np.ndarray  # (3,) reference angular velocity, world frame
    wrench_operator: np.ndarray  # (6,) operator wrench on the handle, world frame, handle centre
    p_handle_m: np.ndarray  # (3,) handle centre at the measured q, master base (the step's forward kinematics)
    quat_handle: np.ndarray  # (4,) handle orientation at the measured q [w, x, y, z] (handle_quaternion)
    in_wall: int  # bit i: the reference is beyond the workspace wall on axis i
    clipped: int  # bits 0-9 the joint that held the reference's step back, 10-19 torque clipped, 20-29 current clipped
    step_fraction: float  # the fraction of the admittance's step the reference took (1: all of it)
    # the same values as Python floats, for callers that pack them (master_core.py's record): no conversion
    q_ref_floats: tuple  # q_ref_rad's 10
    reference_floats: tuple  # p_ref_m's 3, quat_ref's 4, v_ref_m_s's 3, omega_ref_rad_s's 3


class MasterPipeline:
    """Admittance + partitioned IK + computed torque + safety for ViSHaRD10. Not thread-safe; real-time safe."""

    def __init__(self, cfg: MasterConfig, model: RobotModel):
        self.cfg = cfg
        self.model = model
        self.dt = cfg.loop.period_ns * 1e-9
        self.kinematics = ViSHaRD10Kinematics(model)
        self.lo, self.hi = self.kinematics.workspace_bounds(cfg.workspace)
        inset = (1.0 - IK_DOMAIN_FRACTION) * cfg.workspace.margin_m
        g = self.kinematics.geometry
        edge = np.array((2 * g.l3, 2 * g.l1, 2 * g.l6))
        centre = self.kinematics.workspace_centre()
        self._ik_lo, self._ik_hi = centre - edge + inset, centre + edge - inset
        self.admittance = Admittance(cfg.admittance, cfg.workspace, self.lo, self.hi, self.dt)
        self.rotational_ik = RotationalIK(cfg.inverse_kinematics)
        self.joint_control = ComputedTorque(cfg.joint_control, model)
        self.passivity = MasterPassivity(cfg.passivity, self.dt)
        # placements that follow every kinematics update (RobotModel.placement): no accessor call per cycle
        sensor = model.placement("sensor")
        self._R_world_sensor, self._p_world_sensor = sensor.rotation, sensor.translation
        self._p_world_handle = model.placement("handle").translation
        self._names = tuple(j.name for j in model.joints)
        self._q_min, self._q_max = model.limits.position_min_rad, model.limits.position_max_rad
        self._velocity_limit = model.limits.velocity_rad_s
        self._shaping = CycleShaping(model.limits, self.dt, POSITION_TOLERANCE_RAD, self._names)
        self._approach_deceleration = cfg.workspace.approach_deceleration_m_s2
        self._approach_speed = cfg.workspace.approach_speed_m_s
        self._max_step = model.limits.velocity_rad_s * self.dt
        # q' = T q_trans' for q_rot_star' = 0 (assemble is linear): the Jacobian of all ten joints is T J
        T = np.stack([self.kinematics.assemble_velocity(e, np.zeros(4)) for e in np.eye(6)], axis=1)
        centre = self.kinematics.workspace_centre()
        self._speed_limits = ColumnScaledSpeedLimits(self.kinematics.inverse_function_jacobian(centre), T,
                                                     self._velocity_limit)
        self._ik_lo_f, self._ik_hi_f = self._ik_lo.tolist(), self._ik_hi.tolist()
        # the joint limits as floats for _outside_limits
        self._q_min_f, self._q_max_f = self._q_min.tolist(), self._q_max.tolist()
        self._max_step_f = self._max_step.tolist()
        self._finite_limits = all(map(math.isfinite, self._q_min_f + self._q_max_f + self._max_step_f))
        # the measured q's band (CycleShaping.require_measured's), as floats
        self._q_lo_f = (self._q_min - POSITION_TOLERANCE_RAD).tolist()
        self._q_hi_f = (self._q_max + POSITION_TOLERANCE_RAD).tolist()
        self._per_dt = np.full(model.n, 1.0 / self.dt)  # an array times an array costs less than times a float
        self._lo_f, self._hi_f = self.lo.tolist(), self.hi.tolist()
        self.reset(self.kinematics.home_q())

    def reset(self, q_measured: np.ndarray) -> None:
        """Start holding the handle where it is: admittance at rest at the measured pose."""
        q = np.array(q_measured, dtype=float)
        p, q_rot_star = self.kinematics.split(q)
        self.q_rot_star = tuple(q_rot_star.tolist())  # four floats: the pipeline computes on them
        self.admittance.reset(p, self.kinematics.handle_quaternion(q_rot_star))
        self.q_ref = q.copy()
        self._q_ref_floats = tuple(q.tolist())  # q_ref's values, for _outside_limits
        self.dq_ref = np.zeros(self.model.n)
        # the inverse function's Jacobian at the current reference, its entries row by row
        self._jac_floats = self.kinematics.inverse_function_and_jacobian_floats(self.admittance.p_floats)[1]
        self.tau = self.model.gravity_torque(q)  # the torque a held arm already carries: no slew at start

    def _outside_limits(self, q_ref) -> bool:
        """True when the step from the last reference to q_ref (ten floats) breaks a velocity or position limit (or
        is not finite): the cheap test before step_scale, on floats (a NaN fails every comparison)."""
        for q, q_prev, lo, hi, step in zip(q_ref, self._q_ref_floats, self._q_min_f, self._q_max_f, self._max_step_f):
            d = q - q_prev
            if not (lo <= q <= hi and -step <= d <= step):
                return True
        # inside finite limits every value is finite; with an infinite limit an infinite value is outside too
        return not self._finite_limits and not all(map(math.isfinite, q_ref))

    def _fit_step(self, q_trans, jac, q_rot_star):
        """Take only the largest fraction of this cycle's step that keeps every joint within its velocity and
        position limits: the admittance goes back by that fraction (translation and rotation alike) and is
        mapped again, the rotational joints' step is scaled by it. The inverse function's curvature over one
        step can leave the first mapping a hair outside, so it is checked again (MAX_STEP_SCALINGS); if no
        fraction fits, the last reference is held. Floats in and out (the Jacobian's entries row by row): returns
        (q_trans, jac, q_rot_star, q_ref, fraction, mask of the joints that bound it)."""
        adm, kin = self.admittance, self.kinematics
        q_rot_prev = np.array(self.q_rot_star)
        rot_step = np.array(q_rot_star) - q_rot_prev
        q_ref = kin.assemble(q_trans, q_rot_star)
        fraction, clipped = 1.0, 0
        for _ in range(MAX_STEP_SCALINGS):
            s, joint = step_scale(self.q_ref, q_ref, self._max_step, self._q_min, self._q_max)
            if joint < 0:
                return q_trans, jac, q_rot_star, tuple(q_ref.tolist()), fraction, clipped
            clipped |= 1 << joint
            adm.scale_last_step(s)
            fraction *= s
            q_trans, jac = kin.inverse_function_and_jacobian_floats(adm.p_floats)
            q_rot_star = tuple((q_rot_prev + fraction * rot_step).tolist())
            q_ref = kin.assemble(q_trans, q_rot_star)
        if step_scale(self.q_ref, q_ref, self._max_step, self._q_min, self._q_max)[1] < 0:
            return q_trans, jac, q_rot_star, tuple(q_ref.tolist()), fraction, clipped
        adm.scale_last_step(0.0)  # no part of the step fits: hold the last reference, at rest
        q_trans, jac = kin.inverse_function_and_jacobian_floats(adm.p_floats)
        return q_trans, jac, self.q_rot_star, kin.assemble_floats(q_trans, self.q_rot_star), 0.0, clipped

    def sensor_wrench_to_world(self, q: np.ndarray, wrench_sensor: np.ndarray) -> np.ndarray:
        """Operator wrench [N, N m] (6,) from the JR3 frame to the world frame, moments about the handle centre."""
        pin.framesForwardKinematics(self.model.model, self.model.data, q)
        return sensor_wrench_to_world(self._R_world_sensor, self._p_world_sensor - self._p_world_handle, wrench_sensor)

    def step(self, q: np.ndarray, dq: np.ndarray, wrench_sensor: np.ndarray, wrench_feedback: np.ndarray,
             feedback_gain: float = 1.0) -> MasterOutput:
        """One control period.

        q [rad], dq [rad/s] (10,): measured joints. wrench_sensor (6,): the operator's wrench on the handle in
        the JR3 frame. wrench_feedback (6,): h_r, the wrench the slave's tool applies to its environment,
        master base frame. Raises UnsafeCommand on non-finite input or a measured q outside its limits.
        """
        q_floats = q.tolist()
        for x, lo, hi in zip(q_floats, self._q_lo_f, self._q_hi_f):
            if not lo <= x <= hi:  # outside, or NaN: the shaping's check names the joint and raises
                self._shaping.require_measured("q", q)
                break
        if not self._finite_limits:  # an infinite value passes an infinite limit above: the shaping refuses it
            self._shaping.require_measured("q", q)
        feedback = wrench_feedback.tolist()
        # one sum for the three inputs' finiteness (a NaN or inf anywhere makes it not finite); the named check when
        # it fails, which also passes finite values whose squares overflowed
        if not math.isfinite(dq.dot(dq) + wrench_sensor.dot(wrench_sensor) + sum(feedback)):
            require_all_finite(_INPUT_NAMES, dq, wrench_sensor, wrench_feedback)
        h_ext = self.sensor_wrench_to_world(q, wrench_sensor)
        adm, kin = self.admittance, self.kinematics
        p_start, p_start_floats = adm.p_ref, adm.p_floats
        # the speed the inverse function's Jacobian at the reference allows, and braking toward the walls
        v_min, v_max = wall_approach_bounds(p_start_floats, self._lo_f, self._hi_f, self._approach_deceleration,
                                            self._approach_speed, self._speed_limits.of_floats(self._jac_floats))
        # the feedback times the gain, on floats (at gain 1 the feedback itself: the same values)
        displayed = feedback if feedback_gain == 1.0 else [f * feedback_gain for f in feedback]
        h_r = self.passivity.step_floats(displayed, adm.v_floats + adm.omega_floats)
        adm.step_floats([e - r for e, r in zip(h_ext.tolist(), h_r)], v_min, v_max)
        fraction = 1.0
        (x, y, z), (x_lo, y_lo, z_lo), (x_hi, y_hi, z_hi) = adm.p_floats, self._ik_lo_f, self._ik_hi_f
        if not (x_lo < x < x_hi and y_lo < y < y_hi and z_lo < z < z_hi):
            fraction, _ = step_scale(p_start, adm.p_ref, UNBOUNDED3, self._ik_lo, self._ik_hi)  # stay in the domain
            adm.scale_last_step(fraction)
        q_trans, jac = kin.inverse_function_and_jacobian_floats(adm.p_floats)
        q_rot_star, dq_rot_star = self.rotational_ik.step_floats(self.q_rot_star, adm.quat_floats, adm.omega_floats,
                                                                 self.dt)
        q_ref_floats = kin.assemble_floats(q_trans, q_rot_star)
        joint_fraction, clipped_ref = 1.0, 0
        if self._outside_limits(q_ref_floats):
            q_trans, jac, q_rot_star, q_ref_floats, joint_fraction, clipped_ref = self._fit_step(q_trans, jac,
                                                                                                q_rot_star)
            require_finite("joint reference", np.array(q_ref_floats))  # otherwise within the limits, so finite
        q_ref = np.array(q_ref_floats)
        fraction *= joint_fraction
        if joint_fraction < 1.0:
            dq_rot_star = tuple(d * joint_fraction for d in dq_rot_star)
        # the Jacobian times v_ref by ndarray.dot as before (BLAS: another order of the sums would round otherwise)
        dq_ref = np.array(kin.assemble_floats(np.array(jac).reshape(6, 3).dot(adm.v_ref).tolist(), dq_rot_star))
        ddq_ref = (dq_ref - self.dq_ref) * self._per_dt
        self.q_ref, self._q_ref_floats, self.dq_ref, self.q_rot_star, self._jac_floats = (q_ref, q_ref_floats, dq_ref,
                                                                                          q_rot_star, jac)

        tau = self.joint_control.torque(q, dq, q_ref, dq_ref, ddq_ref)
        tau, current, clipped_tau, clipped_cur = self._shaping.torque(tau, self.tau)
        self.tau = tau
        return MasterOutput(
            current_a=current,
            torque_nm=tau,
            q_ref_rad=q_ref,
            p_ref_m=adm.p_ref,
            quat_ref=adm.quat_ref,
            v_ref_m_s=adm.v_ref,
            omega_ref_rad_s=adm.omega_ref,
            wrench_operator=h_ext,
            p_handle_m=np.array(self._p_world_handle),  # a copy: the placement follows the next update
            quat_handle=np.array(self.kinematics.measured_handle_quaternion_floats(q_floats)),
            in_wall=adm.wall_bits(),
            clipped=clipped_ref | (clipped_tau << 10) | (clipped_cur << 20),
            step_fraction=fraction,
            q_ref_floats=q_ref_floats,
            reference_floats=adm.p_floats + adm.quat_floats + adm.v_floats + adm.omega_floats,
        )
