"""The master at its workspace walls: the joint reference is always a pose of the handle, no joint is asked for
more than its limits, and a steady push into any wall or corner stops at the wall, with and without the plant."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from teleop.controllers.master_pipeline import MasterPipeline
from teleop.controllers.models import master_model
from teleop.rt.config import load_master_config, load_slave_config, read_toml
from teleop.schema import build
from teleop.rt.lockstep import LockstepSimulation
from teleop.sim_hw.scenarios import Scenario, Waypoint
from teleop.sim_hw.sim_config import SimConfig

ROOT = Path(__file__).resolve().parents[1]
MASTER = load_master_config(ROOT / "config/master.toml")
SLAVE = load_slave_config(ROOT / "config/slave.toml")
SIM = build(SimConfig, read_toml(ROOT / "config/sim.toml"), "config/sim.toml")
ZERO6 = np.zeros(6)


def world_to_sensor(pipe, q, wrench_world):
    """The JR3 reading that means `wrench_world` (world frame, about the handle centre) at q: the inverse of the
    pipeline's own linear map."""
    A = np.column_stack([pipe.sensor_wrench_to_world(q, e) for e in np.eye(6)])
    return np.linalg.solve(A, wrench_world)


def random_pushes(seed, n):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        d = rng.normal(size=3)
        yield d / np.linalg.norm(d), rng.uniform(3.0, 10.0)


@pytest.mark.parametrize("seed", range(6))
def test_under_any_push_the_reference_is_a_handle_pose_within_the_joint_limits_and_stops_at_the_wall(seed):
    """Perfect joint tracking (the measured joints are the last reference): the property of the reference alone."""
    pipe = MasterPipeline(MASTER, master_model(MASTER))
    kin, limits = pipe.kinematics, pipe.model.limits
    (direction, force_n), = random_pushes(seed, 1)
    wrench_world = np.concatenate((force_n * direction, (0.0, 0.0, 0.0)))
    q, dq = pipe.q_ref.copy(), np.zeros(10)
    g = kin.geometry
    edge = np.array((2 * g.l3, 2 * g.l1, 2 * g.l6))
    centre = kin.workspace_centre()
    for _ in range(5000):
        q_prev = pipe.q_ref.copy()
        out = pipe.step(q, dq, world_to_sensor(pipe, q, wrench_world), ZERO6)
        # (4)-(6): the joint reference is the inverse function of the reference position, with its rotation part
        np.testing.assert_allclose(
            out.q_ref_rad, kin.assemble(kin.inverse_function(out.p_ref_m), kin.rotational_part(out.q_ref_rad)),
            rtol=0, atol=1e-9)
        np.testing.assert_allclose(kin.handle_position(out.q_ref_rad), out.p_ref_m, rtol=0, atol=1e-9)
        # no joint is asked for more than its velocity limit, or to leave its position limits
        assert np.all(np.abs(out.q_ref_rad - q_prev) <= limits.velocity_rad_s * pipe.dt * (1 + 1e-9))
        assert np.all((out.q_ref_rad >= limits.position_min_rad) & (out.q_ref_rad <= limits.position_max_rad))
        assert np.all(np.abs(out.p_ref_m - centre) < edge)
        q, dq = out.q_ref_rad, pipe.dq_ref
    # in a wall the push met, at rest along its normal at f_i / K_w beyond its plane (free to slide along it)
    beyond = np.maximum(out.p_ref_m - pipe.hi, pipe.lo - out.p_ref_m)
    walls = beyond > 0.0
    k_w = MASTER.workspace.wall_stiffness_n_per_m
    assert walls.any()
    expected = np.abs(wrench_world[:3][walls]) / k_w
    np.testing.assert_allclose(beyond[walls], expected, rtol=0.01, atol=5e-6)  # 5e-6 m = 0.1 N: still settling
    assert np.all(np.abs(out.v_ref_m_s[walls]) < 1e-4)


def test_a_push_faster_than_the_joints_allow_is_slowed_not_clipped_joint_by_joint():
    """30 N along x from the centre asks for 5 m/s; the joints allow 0.75 m/s there (q4: 3 rad/s at 4 rad/m).
    The reference moves at the speed its Jacobian allows, q4 at its limit, and stays a pose."""
    pipe = MasterPipeline(MASTER, master_model(MASTER))
    q, dq = pipe.q_ref.copy(), np.zeros(10)
    speeds = []
    for _ in range(400):
        out = pipe.step(q, dq, world_to_sensor(pipe, q, np.array([30.0, 0, 0, 0, 0, 0])), ZERO6)
        speeds.append(out.v_ref_m_s[0])
        q, dq = out.q_ref_rad, pipe.dq_ref
    jac = pipe.kinematics.inverse_function_jacobian(out.p_ref_m)
    assert speeds[-1] == pytest.approx(3.0 / abs(jac[3, 0]), rel=0.01)
    assert abs(pipe.dq_ref[3]) == pytest.approx(3.0, rel=0.01)


def push_with_the_plant(direction, force_n, seconds, arm_damping=5.0):
    """The master pipeline driving its plant, the simulated hand pushing with up to force_n toward a point 0.6 m
    out on the largest axis of `direction` (beyond every wall it points to), read by the master's JR3; no force
    feedback (clutch released). The lightest arm damping the simulation allows, so the handle runs as fast as
    the master lets it."""
    target = tuple((0.6 * np.asarray(direction) / np.abs(direction).max()).tolist())
    intent = (Waypoint(0.0, (0.0, 0.0, 0.0)), Waypoint(0.3, target, push_n=force_n))
    scenario = Scenario("push", "", seconds, (), intent, released=((0.0, seconds + 1.0),), intent_frame="master")
    sim = dataclasses.replace(SIM, operator=dataclasses.replace(SIM.operator, damping_n_s_per_m=arm_damping))
    simulation = LockstepSimulation(MASTER, SLAVE, sim, scenario)
    n = int(round(seconds / simulation.period_s))
    master, kin = simulation.master, simulation.master.kinematics
    p_handle, p_ref, force = np.empty((n + 1, 3)), np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):
        p_handle[k] = kin.handle_position(simulation.master_plant.q_measured)
        simulation.master_half(k)  # raises UnsafeCommand if the master faults
        p_ref[k] = master.admittance.p_ref
        q_measured, jr3 = simulation.master_plant.q_measured, simulation.jr3_master.read().wrench
        force[k] = master.sensor_wrench_to_world(q_measured, jr3)[:3]
    p_handle[n] = kin.handle_position(simulation.master_plant.q_measured)
    return master, p_handle, p_ref, force


AXES = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
CORNERS = [(-1, -1, 0), (1, -1, 1)]  # -x -y saturated q3 with a harder approach deceleration


@pytest.mark.parametrize("direction", AXES + CORNERS, ids=lambda d: "".join("-0+"[c + 1] for c in d))
def test_a_steady_10_n_push_into_a_wall_stops_at_its_plane_and_the_hand_feels_it(direction):
    d = np.array(direction, dtype=float) / np.linalg.norm(direction)
    master, p_handle, p_ref, force = push_with_the_plant(d, 10.0, 3.0)
    beyond = np.maximum(p_handle - master.hi, master.lo - p_handle)
    assert beyond.max() <= 3e-3  # a few mm past the plane at most, on the way in
    tracking = np.linalg.norm(p_handle[1:] - p_ref, axis=1)
    assert tracking.max() <= 3e-3
    # at the end: the handle at rest on every wall the push points to, the hand pushing into each with its 10 N
    axes = np.flatnonzero(d)
    assert np.all(beyond[-300:, axes] > -1e-3)
    assert np.ptp(p_handle[-300:], axis=0).max() < 2e-4
    push = force[-300:].mean(axis=0)
    assert np.all(np.sign(d[axes]) * push[axes] > 1.0)
    assert np.linalg.norm(push) == pytest.approx(10.0, abs=0.5)


def test_a_twist_faster_than_the_wrist_allows_slows_the_whole_reference_which_stays_where_the_joints_are():
    """A moment about z that asks for 10 rad/s at the admittance's damping; (7) shares it between q5 and q10, which
    allow 4 and 5 rad/s. The whole step is scaled, the admittance's orientation with it, so the orientation
    reference never runs ahead of the joints."""
    from teleop.controllers import quaternion as quat

    pipe = MasterPipeline(MASTER, master_model(MASTER))
    kin, limits = pipe.kinematics, pipe.model.limits
    q, dq = pipe.q_ref.copy(), np.zeros(10)
    moment_nm = 10.0 * MASTER.admittance.damping_n_m_s_per_rad[2]  # terminal rate 10 rad/s
    scaled = 0
    for _ in range(1500):
        q_prev = pipe.q_ref.copy()
        out = pipe.step(q, dq, world_to_sensor(pipe, q, np.array([5.0, 0.0, 0.0, 0.0, 0.0, moment_nm])), ZERO6)
        assert np.all(np.abs(out.q_ref_rad - q_prev) <= limits.velocity_rad_s * pipe.dt * (1 + 1e-9))
        orientation = kin.handle_quaternion(kin.rotational_part(out.q_ref_rad))
        assert np.linalg.norm(quat.error_vector(out.quat_ref, orientation)) < 0.01
        scaled += out.step_fraction < 1.0
        q, dq = out.q_ref_rad, pipe.dq_ref
    terminal = moment_nm / MASTER.admittance.damping_n_m_s_per_rad[2]
    assert scaled > 300 and abs(out.omega_ref_rad_s[2]) < 0.9 * terminal
