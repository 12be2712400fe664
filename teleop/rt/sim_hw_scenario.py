"""The world of a scenario for `teleop sim-hw --scenario NAME`, built as `teleop sim` builds it.

Master: the operator's intent is the scenario's, mapped into the master's base frame from the handle's start
pose through the inverse of the clutch (operator_waypoints, with the slave robot config's [engagement]: its
position scale and the rotation of the master base in the slave base), so that an engaged slave follows
the script. Slave: the scenario's objects placed relative to the tool's start position (build_environment).
The operator's arm and the objects' parameters come from the simulation's config (config/sim.toml).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pinocchio as pin

from teleop.controllers import quaternion as quat
from teleop.controllers.engagement import Clutch
from teleop.controllers.robot_model import RobotModel
from teleop.errors import ConfigError
from teleop.rt.lockstep import StartPoses, build_environment, operator_waypoints
from teleop.sim_hw.operator import Operator, OperatorParams
from teleop.sim_hw.scenario_side import EnvironmentWorld, OperatorWorld
from teleop.sim_hw.scenarios import SCENARIOS, Scenario
from teleop.sim_hw.sim_config import SimConfig


def scenario_by_name(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ConfigError(f"--scenario {name!r}: allowed {', '.join(sorted(SCENARIOS))}") from None


def load_sim(path: Path, option: str = "--sim") -> SimConfig:
    """config/sim.toml, validated; a file that is not there is a ConfigError naming the option (never every
    default in its place: a mistyped path would run another world than the one asked for)."""
    from teleop.rt.config import read_toml
    from teleop.schema import build

    path = Path(path)
    if not os.path.exists(path):
        looked_for = "" if path.is_absolute() else f" (looked for {path.resolve()})"
        raise ConfigError(f"{option} {path}: no such config file{looked_for}")
    return build(SimConfig, read_toml(path), str(path))


def _frame_position(model: RobotModel, role: str, q) -> np.ndarray:
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, np.asarray(q, dtype=float))
    return data.oMf[model.frame_id(role)].translation.copy()


def master_world(scenario: Scenario, sim: SimConfig, slave_robot_path: Path, model: RobotModel, q0,
                 period_ns: int, elbow_tracker=None, master_robot_path: Path | None = None,
                 seed: int = 0, hmd=None, head_motion=None) -> OperatorWorld:
    """The operator at the master handle, the intent from the handle's start pose at q0. With elbow_tracker
    (the hardware file's ElbowTrackerConfig) and a scenario with an elbow, the operator's arm is tracked and
    its tracker's datagrams sent to the node (teleop/rt/sim_hw_elbow.py); master_robot_path gives its [elbow].
    With hmd (the hardware file's HmdConfig) and head_motion (a HeadMotion), the operator's head is tracked and its
    tracker's datagrams sent to the node (teleop/rt/sim_hw_head.py)."""
    from teleop.rt.config import load_slave_config

    slave_cfg = load_slave_config(slave_robot_path)
    engagement = slave_cfg.engagement
    clutch = Clutch(engagement)
    from teleop.controllers.vishard10_kinematics import ViSHaRD10Kinematics

    kinematics = ViSHaRD10Kinematics(model)  # the handle pose as the lockstep takes it
    p_h0, q_rot0 = kinematics.split(np.asarray(q0, dtype=float))
    quat_h0 = kinematics.handle_quaternion(q_rot0)
    start = StartPoses(p_h0, quat_h0, np.zeros(3), quat.IDENTITY.copy())  # the tool's start is not used here
    waypoints = operator_waypoints(scenario, start, clutch.R_sm, clutch.scale, clutch.quat_sm)
    operator = Operator(OperatorParams(arm=sim.operator, waypoints=waypoints))
    elbow = None
    if elbow_tracker is not None and scenario.elbow is not None:
        from teleop.rt.config import load_master_config
        from teleop.rt.sim_hw_elbow import SimulatedElbowTracker

        elbow = SimulatedElbowTracker(scenario.elbow, elbow_tracker, load_master_config(master_robot_path), slave_cfg,
                                      p_h0, seed=seed)
    world = OperatorWorld(operator, sim.operator, model, q0, period_ns, elbow=elbow)
    if hmd is not None and head_motion is not None:
        from teleop.rt.sim_hw_head import SimulatedHmd

        world.head = SimulatedHmd(head_motion, hmd, lambda: world.start_ns)
    return world


def slave_world(scenario: Scenario, sim: SimConfig, model: RobotModel, q0, period_ns: int) -> EnvironmentWorld:
    """The scenario's objects, placed from the tool's position at q0."""
    p_t0 = _frame_position(model, "tool", q0)
    return EnvironmentWorld(build_environment(scenario, sim, p_t0), model, q0, period_ns)
