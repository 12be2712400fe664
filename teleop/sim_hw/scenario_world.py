"""A scenario's world at a plant: the operator's hand on the master's handle, the objects at the slave's tool.

Both the lockstep simulation and `teleop sim-hw --scenario` step a side's plant through these, so the
simulated operator and environment are one piece of code whichever runner drives them.

- HandAtHandle: the operator (teleop.sim_hw.operator) pulls the handle toward the scenario's intent. The
  human is evaluated once per control period and held over its sub-steps (the plant's hold_external): an arm
  of 100-1000 N/m and a few kg changes nothing within 1 ms. The hand's mass rides on the handle body of the
  plant (build the plant with `hand_payload`); the master JR3, between hand and handle, measures the arm's
  pull minus the hand's inertia, sampled once per period.
- EnvironmentAtTool: the objects act on the tool at every sub-step of the periods in which the tool can
  reach one (Environment.prepare_step; otherwise no wrench), and the slave JR3 is fed the true wrench of each
  sub-step at its own 8 kHz (a period's samples at once).

A sensor that also carries a tool's weight (the device simulators' JR3: the driver removes the tool's
gravity) gets it added as `weight_sensor`, the tool's gravity wrench in the sensor frame this period.
Pure stepping objects: no clock, no I/O; the scenario time is passed in.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from teleop.controllers.robot_model import RobotModel
from teleop.controllers.wrench import world_wrench_to_sensor
from teleop.sim_hw.environment_base import Environment
from teleop.sim_hw.environment_screw import Screw
from teleop.sim_hw.jr3_model import Jr3Model
from teleop.sim_hw.operator import ArmImpedance, Operator
from teleop.sim_hw.robot_plant import RobotPlant

ZERO6 = np.zeros(6)
ZERO6.setflags(write=False)
# the environment is evaluated in a period when the tool is within |v| T + this of an object (see
# Environment.prepare_step): covering a further 5 mm within 1 ms would take 1e4 m/s^2, far beyond the slave's drives
CONTACT_ARMING_DISTANCE_M = 0.005


def fixed_offset(model: RobotModel, frame_role: str, sensor_role: str, q) -> tuple[np.ndarray, np.ndarray]:
    """(R_frame_sensor (3, 3), r_frame_sensor (3,) [m] in the frame): a sensor's pose on the same body."""
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, np.asarray(q, dtype=float))
    a, b = data.oMf[model.frame_id(frame_role)], data.oMf[model.frame_id(sensor_role)]
    return a.rotation.T @ b.rotation, a.rotation.T @ (b.translation - a.translation)


def hand_payload(arm: ArmImpedance) -> tuple[str, float, float]:
    """The `payload` of a master plant the operator holds: the hand's mass and inertia on the handle body."""
    return ("handle", arm.mass_kg, arm.inertia_kg_m2)


class HandAtHandle:
    """The operator on the handle of a master plant (built with wrench_frame "handle" and hand_payload)."""

    def __init__(self, operator: Operator, arm: ArmImpedance, model: RobotModel, q0, period_s: float):
        self.operator = operator
        self._arm = arm
        self._period_s = float(period_s)
        self._sensor_in_handle = fixed_offset(model, "handle", "sensor", q0)
        gravity = np.array(model.model.gravity.linear)
        self._hand_support = tuple(np.concatenate((-arm.mass_kg * gravity, np.zeros(3))).tolist())
        self._v_prev = (0.0, 0.0, 0.0)
        self._w_prev = (0.0, 0.0, 0.0)
        self._t_s = 0.0
        self._jr3: Jr3Model | None = None
        self._weight: np.ndarray | None = None
        self.wrench_world = ZERO6  # the hand on the handle last period, world frame, at the handle [N, N m]
        self.p_handle_m = None  # the handle's position last period, world frame [m] (None before a step)

    def step(self, plant: RobotPlant, jr3: Jr3Model, current_a: np.ndarray, substeps: int, dt_sub: float,
             t_s: float, weight_sensor: np.ndarray | None = None) -> None:
        """One control period of the plant with the currents [A] held and the hand at scenario time t_s [s];
        the JR3 gets one sample of the hand's wrench (plus weight_sensor (6,) when given)."""
        self._t_s, self._jr3, self._weight = t_s, jr3, weight_sensor
        plant.step(current_a, substeps, dt_sub, external=self._hand, hold_external=True)

    def _hand(self, p, R, v, w, dt):
        """The plant's external wrench: the arm's spring-damper pull (the hand's mass rides on the plant), and
        the JR3 fed with the full hand wrench including the hand's inertia. The pull and the hand's inertia in
        floats: six axes cost less so than as numpy calls (the same arithmetic, so the same values)."""
        arm = self._arm
        self.p_handle_m = p
        fx, fy, fz, mx, my, mz = self.operator.spring_damper_floats(self._t_s, p, R, v, w)
        vx, vy, vz = v.tolist()
        wx, wy, wz = w.tolist()
        pv, pw = self._v_prev, self._w_prev
        m, inertia = arm.mass_kg / self._period_s, arm.inertia_kg_m2 / self._period_s
        # what the sensor between hand and handle measures: the arm's pull minus the hand's inertia
        measured = (fx - m * (vx - pv[0]), fy - m * (vy - pv[1]), fz - m * (vz - pv[2]),
                    mx - inertia * (wx - pw[0]), my - inertia * (wy - pw[1]), mz - inertia * (wz - pw[2]))
        self._v_prev, self._w_prev = (vx, vy, vz), (wx, wy, wz)
        self.wrench_world = measured = np.array(measured)
        R_hs, r_hs = self._sensor_in_handle
        sensed = world_wrench_to_sensor(R.dot(R_hs), R.dot(r_hs), measured)
        self._jr3.step(sensed if self._weight is None else sensed + self._weight, self._period_s)
        # the hand's mass rides on the handle body, so the plant weighs it; the arm carries that weight itself
        # (it is no force between hand and handle, and the sensor does not see it)
        sx, sy, sz, smx, smy, smz = self._hand_support
        return np.array((fx + sx, fy + sy, fz + sz, mx + smx, my + smy, mz + smz))


class EnvironmentAtTool:
    """The scenario's objects at the tool of a slave plant (built with wrench_frame "tool")."""

    def __init__(self, environment: Environment, model: RobotModel, q0, period_s: float):
        self.environment = environment
        self._period_s = float(period_s)
        R_ts, r_ts = fixed_offset(model, "tool", "sensor", q0)
        # the fixed map of a tool-frame wrench of the environment into the JR3's frame (transposed)
        self._tool_to_sensor_t = np.array([world_wrench_to_sensor(R_ts, r_ts, -e) for e in np.eye(6)])
        self.true_tool_wrench = ZERO6  # the tool's wrench on the environment, world frame, at the tip [N, N m]
        self.p_tool_m = np.zeros(3)  # the tool tip at the start of the last period, world frame [m]

    @property
    def in_contact(self) -> bool:
        return self.environment.in_contact

    @property
    def screw_turns(self) -> float:
        """Turns the screw has been driven (0 without a screw)."""
        env = self.environment
        return env.turns if isinstance(env, Screw) else 0.0

    def step(self, plant: RobotPlant, jr3: Jr3Model, current_a: np.ndarray, substeps: int, dt_sub: float,
             weight_sensor: np.ndarray | None = None) -> None:
        """One control period of the plant with the currents [A] held; the JR3 gets each sub-step's wrench
        (plus weight_sensor (6,) when given)."""
        p_tool, _, v_tool, _ = plant.frame_motion()
        self.p_tool_m = p_tool
        reach = math.sqrt(float(v_tool.dot(v_tool))) * self._period_s + CONTACT_ARMING_DISTANCE_M
        env = self.environment
        if env.prepare_step(p_tool, reach):  # the environment on the tool every sub-step, logged for the JR3
            plant.step(current_a, substeps, dt_sub, external=env, log_external=True)
            wrenches, rotations = plant.external_log
            # into the tool frame with each sub-step's rotation, [f, m] R (one stacked product), then into the
            # sensor frame by the fixed map of tool to sensor (the sensor sits on the tool's body)
            tool = np.matmul(wrenches.reshape(-1, 2, 3), rotations)  # rows [R^T f, R^T m]
            block = tool.reshape(-1, 6) @ self._tool_to_sensor_t
            jr3.step_block(block if weight_sensor is None else block + weight_sensor, dt_sub)
            self.true_tool_wrench = -wrenches[-1] if env.in_contact else ZERO6
        else:  # nothing within reach this period: no wrench, the sensor reads its noise (and the weight)
            plant.step(current_a, substeps, dt_sub)
            jr3.step(ZERO6 if weight_sensor is None else weight_sensor, self._period_s)
            self.true_tool_wrench = ZERO6
