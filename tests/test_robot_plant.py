"""The simulated robot plant: Pinocchio forward dynamics with drives (current lag, torque constant, rotor
inertia, friction), end stops, an external wrench at a frame, and encoder readings.

Energy tolerances (semi-implicit Euler at 10 kHz, error of first order in dt):
- no gravity, no friction, no current, 0.5 rad/s RMS random joint velocity: |E - E0| <= 1e-3 E0 over 3 s;
- with gravity (the arm falls freely and whirls at up to ~20-50 rad/s, 10-80 J of kinetic energy):
  |E - E0| <= 2e-2 of the peak kinetic energy over 1 s, and halving dt halves the error (measured: srs7
  5e-4, ViSHaRD10 1e-4, iiwa_like7 1.4e-2: no rotor inertias, its light distal links whirl fastest).
"""

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from teleop.controllers.models import master_model
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.robot_spec import JointSpec
from teleop.controllers.vishard10_kinematics import ViSHaRD10Kinematics
from teleop.drivers.encoder_codec import EncoderCodec
from teleop.errors import ConfigError, UnsafeCommand
from teleop.rt.config import load_master_config
from teleop.schema import build
from teleop.sim_hw.drive_model import DriveModel
from teleop.sim_hw.robot_plant import PlantParams, RobotPlant

ROOT = Path(__file__).resolve().parent.parent
DT = 1e-4  # plant sub-step [s]
SUB = 10  # sub-steps per 1 ms control cycle
TAU_I = 1.0 / (2 * math.pi * 2500.0)  # current-loop time constant [s]
ROBOTS = ["srs7", "iiwa_like7", "vishard10"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot_home(request, load_robot):
    return load_robot(request.param)


class Reference:
    """An independent Pinocchio model of the robot: URDF + armature N^2 J_rotor from the joint specs."""

    def __init__(self, robot: RobotModel, gravity: bool = True):
        self.model = pin.buildModelFromUrdf(str(robot.urdf_path))
        self.model.armature = np.array([j.gear_ratio**2 * j.rotor_inertia_kg_m2 for j in robot.joints])
        if not gravity:
            self.model.gravity = pin.Motion.Zero()
        self.data = self.model.createData()
        self.kt = np.array([j.torque_per_amp_nm for j in robot.joints])

    def mass(self, q):
        m = pin.crba(self.model, self.data, q)
        return np.triu(m) + np.triu(m, 1).T

    def energy(self, q, dq):
        """(kinetic, potential) [J]."""
        return 0.5 * dq @ self.mass(q) @ dq, pin.computePotentialEnergy(self.model, self.data, q)

    def acceleration(self, q, dq, tau):
        return np.linalg.solve(self.mass(q), tau - pin.nonLinearEffects(self.model, self.data, q, dq))

    def frame(self, q, dq, frame_id):
        """(p, R, v, w) of a frame, world frame (LOCAL_WORLD_ALIGNED)."""
        pin.forwardKinematics(self.model, self.data, q, dq)
        placement = pin.updateFramePlacement(self.model, self.data, frame_id)
        twist = pin.getFrameVelocity(self.model, self.data, frame_id, pin.LOCAL_WORLD_ALIGNED)
        return placement.translation.copy(), placement.rotation.copy(), twist.linear.copy(), twist.angular.copy()

    def jacobian(self, q, frame_id):
        return pin.computeFrameJacobian(self.model, self.data, q, frame_id, pin.LOCAL_WORLD_ALIGNED)


# --- a one-joint arm: a link turning about the vertical axis (no gravity torque, no Coriolis) ----------------

ONE_JOINT_URDF = """<?xml version="1.0"?>
<robot name="one_joint">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="0.25 0 0"/><mass value="2.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/></joint>
  <link name="tip"/>
  <joint name="tip_fixed" type="fixed"><parent link="arm"/><child link="tip"/><origin xyz="0.5 0 0"/></joint>
</robot>
"""
ONE_JOINT_LINK_INERTIA = 0.01 + 2.0 * 0.25**2  # about the axis [kg m^2]


def one_joint_spec(**overrides) -> JointSpec:
    values = {
        "name": "j1", "gear_ratio": 100.0, "torque_constant_nm_per_a": 0.05, "efficiency": 0.9,
        "current_limit_a": 5.0, "torque_limit_nm": 20.0, "torque_rate_limit_nm_per_s": 1e4,
        "velocity_limit_rad_s": 5.0, "position_min_rad": -1.0, "position_max_rad": 1.0,
        "rotor_inertia_kg_m2": 1e-5, "coulomb_friction_nm": 0.5, "viscous_friction_nm_s_per_rad": 0.2,
    }
    return JointSpec(**(values | overrides))


@pytest.fixture(scope="module")
def one_joint_urdf(tmp_path_factory):
    path = tmp_path_factory.mktemp("one_joint") / "one_joint.urdf"
    path.write_text(ONE_JOINT_URDF)
    return path


def one_joint(urdf, **overrides) -> tuple[RobotModel, JointSpec, float]:
    """(robot, its joint, total inertia about the axis [kg m^2] including N^2 J_rotor)."""
    spec = one_joint_spec(**overrides)
    robot = RobotModel(urdf, (spec,), {"tool": "tip"})
    return robot, spec, ONE_JOINT_LINK_INERTIA + spec.gear_ratio**2 * spec.rotor_inertia_kg_m2


# --- energy ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ROBOTS)
def test_without_gravity_friction_or_current_the_plant_conserves_kinetic_energy(name, load_robot, free_plant_params):
    robot, q0 = load_robot(name)
    robot.model.gravity = pin.Motion.Zero()  # this test's own copy
    ref = Reference(robot, gravity=False)
    dq0 = np.random.default_rng(1).normal(size=robot.n) * 0.5
    plant = RobotPlant(robot, q0, dq0, params=free_plant_params)
    e0 = sum(ref.energy(plant.q, plant.dq))
    worst = 0.0
    for _ in range(3000):
        plant.step(np.zeros(robot.n), SUB, DT)
        worst = max(worst, abs(sum(ref.energy(plant.q, plant.dq)) - e0))
    assert worst <= 1e-3 * e0
    assert np.linalg.norm(plant.dq) > 0.3  # it did move all the time


@pytest.mark.parametrize("name", ROBOTS)
def test_with_gravity_kinetic_plus_potential_energy_is_conserved_to_first_order_in_dt(name, load_robot, free_plant_params):
    robot, q0 = load_robot(name)
    ref = Reference(robot)
    dq0 = np.random.default_rng(2).normal(size=robot.n) * 0.5

    def worst_error(dt):
        plant = RobotPlant(robot, q0, dq0, params=free_plant_params)
        e0 = sum(ref.energy(plant.q, plant.dq))
        worst = peak_kinetic = 0.0
        for _ in range(1000):
            plant.step(np.zeros(robot.n), round(1e-3 / dt), dt)
            kinetic, potential = ref.energy(plant.q, plant.dq)
            worst, peak_kinetic = max(worst, abs(kinetic + potential - e0)), max(peak_kinetic, kinetic)
        return worst, peak_kinetic

    coarse, peak = worst_error(DT)
    fine, _ = worst_error(DT / 2)
    assert peak > 1.0  # the arm fell and swung: a real test of the potential energy
    assert coarse <= 2e-2 * peak
    assert 0.4 < fine / coarse < 0.6


# --- drives: current lag, torque, acceleration ---------------------------------------------------------------


def test_constant_current_gives_the_pinocchio_acceleration_at_the_state(robot_home, free_plant_params):
    robot, q0 = robot_home
    ref = Reference(robot)
    rng = np.random.default_rng(4)
    limit = np.array([j.current_limit_a for j in robot.joints])
    plant = RobotPlant(robot, q0, params=free_plant_params)
    for joint in range(robot.n):
        q = q0 + rng.uniform(-0.2, 0.2, robot.n)
        dq = rng.normal(size=robot.n)
        current = np.zeros(robot.n)
        current[joint] = rng.uniform(-0.8, 0.8) * limit[joint]  # a single joint under a settled current
        plant.reset(q, dq, current_a=current)
        plant.step(current, 1, DT)
        tau = ref.kt * current
        np.testing.assert_allclose(plant.motor_torque_nm, tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose((plant.dq - dq) / DT, ref.acceleration(q, dq, tau), rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(plant.q, q + DT * plant.dq, rtol=0, atol=1e-15)  # semi-implicit Euler


def test_one_joint_velocity_follows_the_exponential_rise_of_the_current_exactly(one_joint_urdf):
    robot, spec, inertia = one_joint(one_joint_urdf, coulomb_friction_nm=0.0, viscous_friction_nm_s_per_rad=0.0)
    plant = RobotPlant(robot, [0.0])
    u = 2.0  # [A], from zero current
    gain = spec.torque_per_amp_nm / inertia
    t = 0.0
    for substeps in (1, 1, 3, 10, 10, 5):  # however the time is cut, the drive's impulse is exact
        plant.step(np.array([u]), substeps, DT)
        t += substeps * DT
        rise = 1.0 - math.exp(-t / TAU_I)
        assert plant.current_a[0] == pytest.approx(u * rise, rel=1e-12)
        assert plant.dq[0] == pytest.approx(gain * u * (t - TAU_I * rise), rel=1e-10)


@pytest.mark.parametrize("substeps", [1, 10])
def test_the_current_lag_reaches_63_percent_of_a_step_after_its_time_constant(substeps, robot_home):
    robot, q0 = robot_home
    plant = RobotPlant(robot, q0)
    command = 0.5 * np.array([j.current_limit_a for j in robot.joints])
    plant.step(command, substeps, TAU_I / substeps)
    np.testing.assert_allclose(plant.current_a, command * (1 - math.exp(-1.0)), rtol=1e-12)
    plant.step(command, 10, 10 * TAU_I / 10)
    np.testing.assert_allclose(plant.current_a, command * (1 - math.exp(-11.0)), rtol=1e-12)


def test_the_current_command_saturates_at_the_current_limit(robot_home):
    robot, q0 = robot_home
    plant = RobotPlant(robot, q0)
    limit = np.array([j.current_limit_a for j in robot.joints])
    signs = np.where(np.arange(robot.n) % 2 == 0, 1.0, -1.0)
    plant.step(10.0 * limit * signs, SUB, DT)
    plant.step(10.0 * limit * signs, SUB, DT)  # 2 ms = 31 time constants: settled
    np.testing.assert_allclose(plant.current_a, limit * signs, rtol=1e-12)
    np.testing.assert_allclose(plant.motor_torque_nm, limit * signs * Reference(robot).kt, rtol=1e-12)


# --- friction ------------------------------------------------------------------------------------------------


def test_friction_law_slides_at_coulomb_plus_viscous_and_never_reverses_a_rotor_within_a_sub_step():
    specs = [one_joint_spec(name=f"j{i}", coulomb_friction_nm=c, viscous_friction_nm_s_per_rad=b)
             for i, (c, b) in enumerate([(0.5, 0.2), (1.2, 0.0), (0.0, 0.6)])]
    floor = np.array([0.1, 0.3, 0.05])
    drive = DriveModel(specs, floor)
    coulomb, viscous = np.array([0.5, 1.2, 0.0]), np.array([0.2, 0.0, 0.6])
    for v in (2.0, -0.7, 0.01):
        sliding = np.full(3, v)
        np.testing.assert_allclose(drive.friction_torque(sliding, DT), -np.sign(v) * (coulomb + viscous * abs(v)))
    rng = np.random.default_rng(5)
    for dq in rng.normal(size=(500, 3)) * 10.0 ** rng.uniform(-6, 1, size=(500, 1)):
        tau = drive.friction_torque(dq, DT)
        assert np.all(tau * dq <= 0)  # opposes the motion
        assert np.all(np.abs(tau) * DT / floor <= np.abs(dq) * (1 + 1e-12))  # at most stops the rotor
        assert np.all(np.abs(tau) <= coulomb + viscous * np.abs(dq) + 1e-12)  # at most the sliding friction
    np.testing.assert_array_equal(drive.friction_torque(np.zeros(3), DT), np.zeros(3))


def test_a_sliding_joint_decelerates_at_its_friction_then_stops_without_reversing(one_joint_urdf):
    robot, _, inertia = one_joint(one_joint_urdf)
    plant = RobotPlant(robot, [-0.8], [1.0], params=PlantParams(end_stops=False))
    zero = np.zeros(1)
    plant.step(zero, 1, DT)
    assert (plant.dq[0] - 1.0) / DT == pytest.approx(-(0.5 + 0.2 * 1.0) / inertia, rel=1e-9)
    velocities = [plant.dq[0]]
    for _ in range(600):
        plant.step(zero, SUB, DT)
        velocities.append(plant.dq[0])
    v = np.array(velocities)
    assert np.all(v >= 0) and np.all(np.diff(v) <= 0)  # no reversal, no chatter, no energy from friction
    assert v[-1] < 1e-12  # stopped (the sliding phase lasts ~0.3 s)
    assert plant.q[0] < -0.8 + 1.0 * 0.4


def test_a_torque_below_coulomb_friction_holds_the_joint_and_one_above_moves_it(one_joint_urdf):
    robot, spec, inertia = one_joint(one_joint_urdf)
    floor = spec.gear_ratio**2 * spec.rotor_inertia_kg_m2
    plant = RobotPlant(robot, [0.0])
    held = np.array([0.6 * 0.5 / spec.torque_per_amp_nm])  # 0.3 N m against 0.5 N m of Coulomb friction
    for _ in range(1000):
        plant.step(held, SUB, DT)
    # the stick law lets a held joint creep at most at dt tau / I (see drive_model)
    assert 0 <= plant.dq[0] <= DT * 0.3 / floor
    assert plant.q[0] <= 1.0 * DT * 0.3 / floor
    plant.reset([0.0])
    pushed = np.array([2.0 * 0.5 / spec.torque_per_amp_nm])  # 1.0 N m: slides, accelerating at ~(1 - 0.5) / I
    for _ in range(100):
        plant.step(pushed, SUB, DT)
    assert plant.dq[0] == pytest.approx(0.5 / inertia * 0.1, rel=0.1)


# --- contact: stiff wall and end stops -----------------------------------------------------------------------


class Wall:
    """The half-space beyond the plane p[axis] = height [m], its normal (+-1 along axis) pointing out of it:
    Kelvin-Voigt contact that never pulls; counts its calls."""

    def __init__(self, height, stiffness, damping, axis=2, normal=1.0):
        self.height, self.k, self.c, self.axis, self.normal = height, stiffness, damping, axis, normal
        self.out = np.zeros(6)
        self.calls = 0

    def penetration(self, p):
        return self.normal * (self.height - p[self.axis])

    def wrench_on_tool(self, p, R, v, w, dt):
        self.calls += 1
        depth = self.penetration(p)
        force = max(0.0, self.k * depth - self.c * self.normal * v[self.axis]) if depth > 0 else 0.0
        self.out[self.axis] = self.normal * force
        return self.out

    def energy(self, p):
        depth = self.penetration(p)
        return 0.5 * self.k * depth * depth if depth > 0 else 0.0


def test_pressing_on_a_1e5_n_per_m_wall_through_a_constant_current_settles_and_never_gains_energy(load_robot):
    robot, q0 = load_robot("srs7")
    ref = Reference(robot)
    tool = robot.frame_id("tool")
    p0 = ref.frame(q0, np.zeros(robot.n), tool)[0]
    push_n = 30.0
    # gravity compensation at home plus a 30 N push down at the tool, the wall 2 mm below the tool
    tau = pin.computeGeneralizedGravity(ref.model, ref.data, q0) + ref.jacobian(q0, tool).T @ [0, 0, -push_n, 0, 0, 0]
    command = tau / ref.kt
    wall = Wall(p0[2] - 0.002, 1e5, 20.0)  # damping ratio ~0.02 for a few kg at the tool: light
    plant = RobotPlant(robot, q0, wrench_frame="tool")
    plant.reset(q0, current_a=command)  # settled current: the torque is constant, tau^T q is its potential
    energies, forces = [], []
    for _ in range(1000):
        plant.step(command, SUB, DT, wall)
        q, dq = plant.q, plant.dq
        kinetic, potential = ref.energy(q, dq)
        energies.append(kinetic + potential + wall.energy(ref.frame(q, dq, tool)[0]) - tau @ q)
        forces.append(plant.external_wrench[2])
    energies, forces = np.array(energies), np.array(forces)
    assert max(forces) > 2 * push_n  # it hit the wall
    assert np.all(np.diff(energies) <= 1e-6)  # friction and the wall's damping only take energy out
    assert forces[-100:].mean() == pytest.approx(push_n, rel=0.01)
    assert forces[-100:].std() < 0.01 * push_n  # no sustained oscillation
    assert np.linalg.norm(plant.dq) < 1e-3
    assert wall.calls == 1000 * SUB


def test_bouncing_between_1e5_n_per_m_walls_without_damping_or_friction_keeps_its_energy(one_joint_urdf, free_plant_params):
    # the tip (0.5 m from the axis) turns in the horizontal plane and bounces between two walls y = +-0.3 m
    robot, _, inertia = one_joint(one_joint_urdf, coulomb_friction_nm=0.0, viscous_friction_nm_s_per_rad=0.0)
    walls = [Wall(0.3, 1e5, 0.0, axis=1, normal=-1.0), Wall(-0.3, 1e5, 0.0, axis=1, normal=1.0)]

    def both(p, R, v, w, dt):
        return walls[0].wrench_on_tool(p, R, v, w, dt) + walls[1].wrench_on_tool(p, R, v, w, dt)

    plant = RobotPlant(robot, [0.0], [6.0], wrench_frame="tool", params=free_plant_params)
    e0 = 0.5 * inertia * 36.0
    free_error, contact_error, bounces = 0.0, 0.0, 0
    for _ in range(1000):
        before = plant.dq[0]
        plant.step(np.zeros(1), SUB, DT, both)
        bounces += np.sign(plant.dq[0]) != np.sign(before)
        p = np.array([0.5 * math.cos(plant.q[0]), 0.5 * math.sin(plant.q[0]), 0.0])
        spring = walls[0].energy(p) + walls[1].energy(p)
        error = abs(0.5 * inertia * plant.dq[0] ** 2 + spring - e0)
        if spring > 0:
            contact_error = max(contact_error, error)
        else:
            free_error = max(free_error, error)
    assert bounces >= 4  # one every 0.21 s
    assert free_error < 1e-3 * e0  # after every bounce the energy is back: contact neither adds nor takes any
    assert contact_error < 0.05 * e0  # within a contact, the integrator's O(omega dt) energy oscillation (~3 %)


def test_an_end_stop_holds_a_joint_driven_into_it_and_never_pulls(one_joint_urdf):
    robot, spec, _ = one_joint(one_joint_urdf, coulomb_friction_nm=0.0, viscous_friction_nm_s_per_rad=0.0)
    params = PlantParams(end_stop_margin_rad=0.05, end_stop_stiffness_nm_per_rad=2e4)
    plant = RobotPlant(robot, [0.9], params=params)
    stop = 1.0 + 0.05
    torque = 4.0  # [N m]
    command = np.array([torque / spec.torque_per_amp_nm])
    q_seen = []
    for _ in range(1500):
        plant.step(command, SUB, DT)
        q_seen.append(plant.q[0])
    impact_energy = torque * (stop - 0.9)  # [J] at the stop, from rest at 0.9 rad
    assert max(q_seen) < stop + math.sqrt(2 * impact_energy / 2e4) + torque / 2e4  # the stop held the impact
    assert plant.q[0] == pytest.approx(stop + torque / 2e4, rel=1e-3)  # at rest where the spring balances it
    assert abs(plant.dq[0]) < 1e-6
    # leaving the stop faster than the spring pushes: the damper would pull, the stop lets go instead
    plant.reset([stop + 0.001], [-5.0])
    plant.step(np.zeros(1), 1, DT)
    assert plant.dq[0] == -5.0
    # without end stops the joint runs through its limits
    free = RobotPlant(robot, [0.9], params=PlantParams(end_stops=False))
    for _ in range(300):
        free.step(command, SUB, DT)
    assert free.q[0] > stop + 0.1


# --- external wrench -----------------------------------------------------------------------------------------


def wrench_case(robot_home, seed: int, speed: float = 1.0):
    """(robot, frame role, frame id, Reference, q near home, dq, a random wrench) for the external-wrench tests."""
    robot, q0 = robot_home
    role = "handle" if robot.n == 10 else "tool"
    rng = np.random.default_rng(seed)
    q, dq = q0 + rng.uniform(-0.2, 0.2, robot.n), rng.normal(size=robot.n) * speed
    wrench = rng.normal(size=6) * [20, 20, 20, 2, 2, 2]
    return robot, role, robot.frame_id(role), Reference(robot), q, dq, wrench


def test_the_wrench_callback_sees_the_frame_kinematics_and_its_wrench_acts_through_the_jacobian(robot_home, free_plant_params):
    robot, role, frame, ref, q, dq, wrench = wrench_case(robot_home, 6)
    seen = []

    def record(p, R, v, w, dt):
        seen.append((p.copy(), R.copy(), v.copy(), w.copy(), dt))
        return wrench

    plant = RobotPlant(robot, q, dq, wrench_frame=role, params=free_plant_params)
    plant.step(np.zeros(robot.n), 1, DT, record)
    p, R, v, w, dt = seen[0]
    p_ref, R_ref, v_ref, w_ref = ref.frame(q, dq, frame)
    np.testing.assert_allclose(p, p_ref, atol=1e-12)
    np.testing.assert_allclose(R, R_ref, atol=1e-12)
    np.testing.assert_allclose(v, v_ref, atol=1e-12)
    np.testing.assert_allclose(w, w_ref, atol=1e-12)
    assert dt == DT
    expected = ref.acceleration(q, dq, ref.jacobian(q, frame).T @ wrench)
    np.testing.assert_allclose((plant.dq - dq) / DT, expected, rtol=1e-8, atol=1e-8)
    np.testing.assert_array_equal(plant.external_wrench, wrench)
    # called once per sub-step with the state of that sub-step; an object with wrench_on_tool works as well
    wall = Wall(-100.0, 1e5, 0.0)
    plant.step(np.zeros(robot.n), SUB, DT, wall)
    assert wall.calls == SUB
    plant.step(np.zeros(robot.n), SUB, DT, lambda p, R, v, w, dt: None)  # None: no wrench
    np.testing.assert_array_equal(plant.external_wrench, np.zeros(6))


def test_a_held_external_wrench_is_asked_once_per_step_and_acts_through_the_jacobian_at_its_start(robot_home, free_plant_params):
    robot, role, frame, ref, q, dq, wrench = wrench_case(robot_home, 8, speed=0.3)
    seen = []

    def record(p, R, v, w, dt):
        seen.append((p.copy(), v.copy(), dt))
        return wrench

    held = RobotPlant(robot, q, dq, wrench_frame=role, params=free_plant_params)
    held.step(np.zeros(robot.n), SUB, DT, record, hold_external=True)
    assert len(seen) == 1 and seen[0][2] == pytest.approx(SUB * DT)
    p_ref, _, v_ref, _ = ref.frame(q, dq, frame)
    np.testing.assert_allclose(seen[0][0], p_ref, atol=1e-12)
    np.testing.assert_allclose(seen[0][1], v_ref, atol=1e-12)
    np.testing.assert_array_equal(held.external_wrench, wrench)
    # the same as adding J(q_start)^T wrench to the joint torque over the step
    tau_held = ref.jacobian(q, frame).T @ wrench
    by_hand = RobotPlant(robot, q, dq, wrench_frame=role, params=free_plant_params)
    by_hand.step(np.zeros(robot.n), SUB, DT)
    # ... whose effect, to first order, is M^-1 tau_held over the step
    np.testing.assert_allclose((held.dq - by_hand.dq) / (SUB * DT), ref.acceleration(q, dq, tau_held)
                               - ref.acceleration(q, dq, np.zeros(robot.n)), rtol=0.02, atol=0.02)
    # and within a fraction of a per-sub-step evaluation of the same constant wrench
    per_sub = RobotPlant(robot, q, dq, wrench_frame=role, params=free_plant_params)
    per_sub.step(np.zeros(robot.n), SUB, DT, lambda p, R, v, w, dt: wrench)
    assert np.abs(per_sub.dq - held.dq).max() < 0.02 * np.abs(held.dq - by_hand.dq).max()


def test_a_logged_step_keeps_each_sub_steps_wrench_and_frame_rotation(robot_home, free_plant_params):
    robot, role, frame, ref, q, dq, wrench = wrench_case(robot_home, 10)
    seen = []

    def every_other(p, R, v, w, dt):  # a wrench on even sub-steps, none on odd ones
        seen.append(R.copy())
        return wrench * (len(seen) + 1) if len(seen) % 2 else None

    plant = RobotPlant(robot, q, dq, wrench_frame=role, params=free_plant_params)
    plant.step(np.zeros(robot.n), SUB, DT, every_other, log_external=True)
    wrenches, rotations = plant.external_log
    assert wrenches.shape == (SUB, 6) and rotations.shape == (SUB, 3, 3)
    for i in range(SUB):
        np.testing.assert_array_equal(wrenches[i], wrench * (i + 2) if i % 2 == 0 else np.zeros(6))
        np.testing.assert_array_equal(rotations[i], seen[i])
    assert not np.array_equal(rotations[0], rotations[-1])  # the frame turned within the step


def test_frame_motion_is_the_frame_kinematics_at_the_current_state(robot_home, free_plant_params):
    robot, role, frame, ref, q, dq, _ = wrench_case(robot_home, 9)
    plant = RobotPlant(robot, q, dq, wrench_frame=role, params=free_plant_params)
    for got, want in zip(plant.frame_motion(), ref.frame(q, dq, frame)):
        np.testing.assert_allclose(got, want, atol=1e-12)
    with pytest.raises(ValueError, match="wrench_frame"):
        RobotPlant(robot, q, dq, params=free_plant_params).frame_motion()


def test_the_plant_leaves_the_controllers_robot_model_untouched(robot_home):
    robot, q0 = robot_home
    armature, gravity = robot.model.armature.copy(), robot.model.gravity.linear.copy()
    ddq = robot.data.ddq.copy()
    plant = RobotPlant(robot, q0, params=PlantParams(friction=False))
    assert plant.model is not robot.model and plant.data is not robot.data
    plant.step(np.ones(robot.n), SUB, DT)
    np.testing.assert_array_equal(robot.model.armature, armature)
    np.testing.assert_array_equal(robot.model.gravity.linear, gravity)
    np.testing.assert_array_equal(robot.data.ddq, ddq)
    expected = [j.gear_ratio**2 * j.rotor_inertia_kg_m2 for j in robot.joints]
    np.testing.assert_allclose(plant.model.armature, expected, rtol=1e-15)


# --- encoders ------------------------------------------------------------------------------------------------


def test_encoder_readings_quantise_wrap_and_decode_to_the_true_angle_within_half_a_count(load_robot, free_plant_params):
    robot, q0 = load_robot("srs7")
    offsets = [2**31 - 50, -(2**31) + 50, 0, 7, -7, 2**31 - 1, 123456]
    plant = RobotPlant(robot, q0, np.full(robot.n, 0.3), params=free_plant_params, encoder_offset_counts=offsets)
    codec = EncoderCodec.from_joints(robot.joints, offsets)
    signs_seen = set()
    for _ in range(300):  # free fall under gravity: every joint moves through many counts
        plant.step(np.zeros(robot.n), SUB, DT)
        counts = plant.encoder_counts
        assert counts.dtype == np.int32
        np.testing.assert_array_equal(counts, codec.encode(plant.q))
        assert np.all(np.abs(plant.q_measured - plant.q) <= 0.5 * codec.resolution_rad * (1 + 1e-9))
        signs_seen.add(int(np.sign(counts[0])))
    assert signs_seen == {-1, 1}  # joint 1's counter wrapped on the way
    np.testing.assert_allclose(codec.resolution_rad[0], 2 * math.pi / (4096 * 160.0))


# --- determinism, validation, speed-relevant behaviour -----------------------------------------------------


def test_the_same_inputs_give_bit_identical_states(load_robot):
    robot, q0 = load_robot("srs7")
    ref = Reference(robot)
    p0 = ref.frame(q0, np.zeros(robot.n), robot.frame_id("tool"))[0]
    rng = np.random.default_rng(7)
    commands = rng.normal(size=(200, robot.n)) * 2.0
    runs = []
    for _ in range(2):
        plant = RobotPlant(robot, q0, wrench_frame="tool")
        wall = Wall(p0[2] - 0.001, 1e5, 20.0)
        history = []
        for command in commands:
            plant.step(command, SUB, DT, wall)
            history.append(np.concatenate([plant.q, plant.dq, plant.current_a, plant.external_wrench]).tobytes())
            history.append(plant.encoder_counts.tobytes())
        runs.append(history)
    assert runs[0] == runs[1]


def test_bad_inputs_are_refused_with_what_was_wrong(robot_home):
    robot, q0 = robot_home
    plant = RobotPlant(robot, q0)
    with pytest.raises(ValueError, match="shape"):
        plant.step(np.zeros(robot.n + 1), SUB, DT)
    command = np.zeros(robot.n)
    command[0] = math.nan
    with pytest.raises(UnsafeCommand, match="non-finite"):
        plant.step(command, SUB, DT)
    with pytest.raises(ValueError, match="substeps"):
        plant.step(np.zeros(robot.n), 0, DT)
    with pytest.raises(ValueError, match="dt_substep"):
        plant.step(np.zeros(robot.n), SUB, 0.0)
    with pytest.raises(ValueError, match="wrench_frame"):
        plant.step(np.zeros(robot.n), SUB, DT, lambda p, R, v, w, dt: np.zeros(6))
    with pytest.raises(ValueError, match="q0"):
        RobotPlant(robot, q0[:-1])
    with pytest.raises(ValueError, match="'elbow_tip' is not a frame role"):
        RobotPlant(robot, q0, wrench_frame="elbow_tip")


def test_plant_params_load_from_toml_with_errors_that_name_the_key():
    params = build(PlantParams, {"end_stop_margin_rad": 0.1, "friction": False}, "sim.toml", "plant")
    assert params.end_stop_margin_rad == 0.1 and params.friction is False
    with pytest.raises(ConfigError, match="plant.current_loop_bandwidth_hz"):
        build(PlantParams, {"current_loop_bandwidth_hz": -1.0}, "sim.toml", "plant")
    with pytest.raises(ConfigError, match="unknown key plant.stiffness"):
        build(PlantParams, {"stiffness": 1.0}, "sim.toml", "plant")


def test_payload_adds_its_mass_to_the_carrying_body():
    """A hand of mass m gripping the handle: the plant's total mass grows by m, the controllers' model not."""
    robot = master_model(load_master_config(ROOT / "config/master.toml"))
    q0 = np.array(ViSHaRD10Kinematics(robot).home_q())
    plain = RobotPlant(robot, q0, wrench_frame="handle")
    held = RobotPlant(robot, q0, wrench_frame="handle", payload=("handle", 2.0, 0.005))
    mass = lambda m: sum(i.mass for i in m.inertias)
    assert mass(held.model) - mass(plain.model) == pytest.approx(2.0)
    assert mass(robot.model) == pytest.approx(mass(plain.model))
    # the payload sits at the handle: gravity on it pulls the handle down with 2 g
    g_plain = pin.computeGeneralizedGravity(plain.model, plain.data, q0)
    g_held = pin.computeGeneralizedGravity(held.model, held.data, q0)
    pin.computeJointJacobians(plain.model, plain.data, q0)
    J = pin.getFrameJacobian(plain.model, plain.data, robot.frame_id("handle"), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(g_held - g_plain, J[:3].T @ np.array([0, 0, 2.0 * 9.81]), atol=1e-9)
