"""What the config check refuses at load, before anything runs, and what it only warns about: physically
impossible URDF inertias, joint limits that disagree, home poses outside the ranges or singular, drives whose
torque and current limits disagree, extra movable joints and their locking, tool and sensor offsets."""

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from teleop.controllers.drive_checks import drive_warnings
from teleop.controllers.home_pose import home_pose_problem
from teleop.controllers.models import slave_model
from teleop.controllers.slave_kinematics import SlaveKinematics
from teleop.controllers.urdf_checks import inertia_problem
from teleop.errors import ConfigError
from teleop.rt.config import load_master_config, load_slave_config, read_toml

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "tests" / "models"
SHIPPED_SLAVE = ROOT / "config" / "slave.toml"
SHIPPED_URDF = ROOT / "teleop" / "models" / "slave_srs7.urdf"
NEW_ARM = MODELS / "srs_gripper7.toml"


def slave_table(path=SHIPPED_SLAVE) -> dict:
    table = read_toml(path)
    urdf = table["robot"]["urdf"]
    if not urdf.startswith("package://"):
        table["robot"]["urdf"] = str((Path(path).parent / urdf).resolve())
    return table


def with_urdf(tmp_path, urdf_text: str, table: dict | None = None) -> tuple[Path, dict]:
    """The shipped slave config pointing at a modified copy of its URDF."""
    path = tmp_path / "arm.urdf"
    path.write_text(urdf_text)
    table = slave_table() if table is None else table
    table["robot"]["urdf"] = str(path)
    return tmp_path / "slave.toml", table


# --- inertias ----------------------------------------------------------------------------------------------


def random_rigid_body(rng) -> tuple[float, np.ndarray]:
    """Mass and inertia about the CoM of a random cloud of point masses: a body that exists."""
    masses = rng.uniform(0.1, 2.0, size=12)
    points = rng.normal(size=(12, 3)) * rng.uniform(0.01, 0.3, size=3)
    com = masses @ points / masses.sum()
    r = points - com
    inertia = sum(m * (np.dot(p, p) * np.eye(3) - np.outer(p, p)) for m, p in zip(masses, r))
    return float(masses.sum()), inertia


def test_every_body_made_of_point_masses_passes_the_inertia_check():
    rng = np.random.default_rng(1)
    for _ in range(200):
        mass, inertia = random_rigid_body(rng)
        assert inertia_problem(mass, inertia) is None


@pytest.mark.parametrize("mass, diagonal, why", [
    (-1.0, (0.01, 0.01, 0.01), r"mass = -1 kg \(must be >= 0\)"),
    (1.0, (0.01, -0.01, 0.01), "not positive definite"),
    (1.0, (0.0, 0.01, 0.01), "not positive definite"),
    (1.0, (0.01, 0.01, 0.05), "violate the triangle inequality"),
])
def test_an_impossible_link_is_refused_at_load_naming_the_link(tmp_path, mass, diagonal, why):
    text = SHIPPED_URDF.read_text()
    ixx, iyy, izz = diagonal
    text = text.replace('<mass value="2.8"/>\n      <inertia ixx="0.03945" ixy="0" ixz="0" iyy="0.03945" iyz="0" izz="0.004235"/>',
                        f'<mass value="{mass}"/>\n      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>')
    assert f'<mass value="{mass}"/>' in text
    path, table = with_urdf(tmp_path, text)
    with pytest.raises(ConfigError, match=f"link 'upper_arm_link' is physically impossible: .*{why}"):
        load_slave_config(path, table)


def test_a_massless_link_without_inertia_is_a_frame_and_allowed():
    assert inertia_problem(0.0, np.zeros((3, 3))) is None
    assert "inertia without mass" in inertia_problem(0.0, np.eye(3) * 1e-3)


# --- joint limits: URDF against config ----------------------------------------------------------------------


def test_config_limits_wider_than_the_urdfs_are_refused_naming_the_joint_and_both_ranges():
    table = slave_table()
    table["robot"]["joints"][2]["position_max_rad"] = 3.0  # the URDF says 2.9
    with pytest.raises(ConfigError, match=r"joint shoulder_3: config position limits \[-2\.9, 3\] rad lie outside "
                                          r"the URDF's \[-2\.9, 2\.9\]"):
        load_slave_config(SHIPPED_SLAVE, table)


@pytest.mark.parametrize("key, value, urdf", [("velocity_limit_rad_s", 2.5, "2"), ("torque_limit_nm", 120.0, "110")])
def test_a_config_velocity_or_torque_above_the_urdfs_is_refused(key, value, urdf):
    table = slave_table()
    table["robot"]["joints"][0][key] = value
    with pytest.raises(ConfigError, match=f"joint shoulder_1: config {key} = {value:g} .* exceeds the URDF's limit "
                                          f"{urdf}; allowed <= {urdf}"):
        load_slave_config(SHIPPED_SLAVE, table)


def test_narrower_config_limits_are_used_and_the_check_says_so():
    table = slave_table()
    table["robot"]["joints"][0]["position_min_rad"] = -2.0
    warnings = []
    cfg = load_slave_config(SHIPPED_SLAVE, table, warnings)
    assert slave_model(cfg).limits.position_min_rad[0] == -2.0
    assert warnings == ["joint shoulder_1: config position limits [-2, 2.9] rad are narrower than the URDF's "
                        "[-2.9, 2.9]; the config's are used"]


@pytest.mark.parametrize("path", [SHIPPED_SLAVE, NEW_ARM])
def test_the_shipped_configs_and_the_new_arm_load_without_warnings(path):
    warnings = []
    load_slave_config(path, warnings=warnings)
    load_master_config(ROOT / "config" / "master.toml", warnings=warnings)
    assert warnings == []


# --- home pose ---------------------------------------------------------------------------------------------


def test_a_home_pose_outside_a_joint_range_is_refused_naming_joint_value_and_range():
    table = slave_table()
    table["robot"]["home_q_rad"] = [0.0, 0.6, 0.0, 2.7, 0.0, 1.14, 0.0]
    with pytest.raises(ConfigError, match=r"robot\.home_q_rad: joint elbow = 2\.7 rad is outside its range "
                                          r"\[0\.05, 2\.6\]$"):
        load_slave_config(SHIPPED_SLAVE, table)


def suggested_pose(message: str) -> list[float]:
    return [float(v) for v in re.search(r"set robot\.home_q_rad = \[([^\]]+)\]", message).group(1).split(",")]


@pytest.mark.parametrize("config", [SHIPPED_SLAVE, NEW_ARM, MODELS / "iiwa_like7.toml"])
def test_a_singular_default_home_is_refused_in_one_line_with_a_pose_that_passes(config):
    table = slave_table(config)
    del table["robot"]["home_q_rad"]
    with pytest.raises(ConfigError) as info:
        load_slave_config(config, table)
    message = str(info.value)
    assert "\n" not in message
    assert "the default home pose (no robot.home_q_rad: the middle of every joint range)" in message
    assert "is singular for configuration control" in message
    table["robot"]["home_q_rad"] = suggested_pose(message)  # what the message says to set is accepted
    cfg = load_slave_config(config, table)
    kin = SlaveKinematics(slave_model(cfg), cfg.swivel)
    assert home_pose_problem(kin, np.array(cfg.robot.home_q_rad), 0.02) is None


def test_a_given_home_pose_with_the_elbow_on_the_shoulder_wrist_line_is_refused():
    table = slave_table(MODELS / "iiwa_like7.toml")
    table["robot"]["home_q_rad"] = [0.0, 0.3, 0.0, 0.0, 0.0, 0.5, 0.0]  # a4 = 0: the arm straight
    with pytest.raises(ConfigError, match=r"robot\.home_q_rad = \[0, 0\.3, 0, 0, 0, 0\.5, 0\] is singular .* the "
                                          r"elbow \(or wrist\) is 15\.0 mm from its singular line .*needs >= 30 mm"):
        load_slave_config(MODELS / "iiwa_like7.toml", table)


def test_a_home_pose_below_the_singular_value_bound_is_refused_naming_the_bound():
    table = slave_table()
    table["robot"]["home_q_rad"] = [0.0, 0.6, 0.0, 1.4, 0.0, 0.0, 0.0]  # wrist_1 and wrist_3 aligned
    with pytest.raises(ConfigError, match=r"sigma_min of the augmented Jacobian is .* \(needs >= 0\.02, "
                                          r"configuration_control\.singular_value_threshold\)"):
        load_slave_config(SHIPPED_SLAVE, table)


# --- drives ------------------------------------------------------------------------------------------------


def drive(**overrides):
    from teleop.controllers.robot_spec import JointSpec

    base = dict(name="j", gear_ratio=100.0, torque_constant_nm_per_a=0.1, efficiency=0.8, current_limit_a=10.0,
                torque_limit_nm=76.0, torque_rate_limit_nm_per_s=1e4, velocity_limit_rad_s=2.0,
                position_min_rad=-1.0, position_max_rad=1.0)
    return JointSpec(**{**base, **overrides})  # N eta kt i_max = 80 N m


def test_a_torque_limit_the_drive_cannot_reach_is_reported_with_the_product():
    (w,) = drive_warnings((drive(torque_limit_nm=90.0),))
    assert w == ("joint j: torque_limit_nm = 90 can never be reached: gear_ratio x efficiency x "
                 "torque_constant_nm_per_a x current_limit_a = 100 x 0.8 x 0.1 x 10 = 80 N m")


def test_a_current_limit_that_the_torque_limit_never_lets_be_used_is_reported():
    (w,) = drive_warnings((drive(torque_limit_nm=40.0),))
    assert w.startswith("joint j: current_limit_a = 10 can never be used above 5 A (50 %)")


def test_a_drive_sized_for_its_torque_limit_passes():
    assert drive_warnings((drive(), drive(torque_limit_nm=80.0))) == []


def test_the_drive_check_runs_at_load():
    table = slave_table()
    table["robot"]["joints"][6]["current_limit_a"] = 2.0
    warnings = []
    load_slave_config(SHIPPED_SLAVE, table, warnings)
    assert any(w.startswith("joint wrist_3: torque_limit_nm = 8 can never be reached") for w in warnings)


# --- extra joints, locking, offsets ------------------------------------------------------------------------


def test_extra_movable_joints_are_named_with_the_config_that_locks_them():
    table = slave_table(NEW_ARM)
    del table["robot"]["locked_joints"]
    with pytest.raises(ConfigError, match=r"the URDF has movable joints the config does not list: "
                                          r"\['gripper_finger_left_joint', 'gripper_finger_right_joint'\]; .*"
                                          r'robot\.locked_joints = \[\{ name = "gripper_finger_left_joint"'):
        load_slave_config(NEW_ARM, table)


@pytest.mark.parametrize("locked, message", [
    ({"name": "no_such_joint", "position_rad": 0.0}, "'no_such_joint' is not a movable joint of the URDF"),
    ({"name": "gripper_finger_left_joint", "position_rad": 0.05}, r"position_rad = 0\.05 is outside the URDF's "
                                                                   r"limits \[0, 0\.04\]"),
])
def test_a_bad_locked_joint_is_refused_naming_it(locked, message):
    table = slave_table(NEW_ARM)
    table["robot"]["locked_joints"] = [locked, {"name": "gripper_finger_right_joint", "position_rad": 0.0}]
    with pytest.raises(ConfigError, match=message):
        load_slave_config(NEW_ARM, table)


def test_the_master_refuses_a_locked_joint_that_is_not_in_its_urdf():
    table = read_toml(ROOT / "config" / "master.toml")
    table["robot"]["urdf"] = str(ROOT / "teleop" / "models" / "vishard10.urdf")
    table["robot"]["locked_joints"] = [{"name": "q11", "position_rad": 0.0}]
    with pytest.raises(ConfigError, match=r"robot\.locked_joints: 'q11' is not a movable joint of the URDF"):
        load_master_config(ROOT / "config" / "master.toml", table)


def test_a_locked_joint_holds_its_frames_at_the_locked_position():
    def finger_offset(opening):
        table = slave_table(NEW_ARM)
        table["robot"]["locked_joints"][0]["position_rad"] = opening
        model = slave_model(load_slave_config(NEW_ARM, table))
        assert model.n == 7
        data = model.model.createData()
        pin.framesForwardKinematics(model.model, data, np.zeros(7))
        base = data.oMf[model.model.getFrameId("gripper_base_link")]
        finger = data.oMf[model.model.getFrameId("gripper_finger_left")]
        return base.actInv(finger).translation

    np.testing.assert_allclose(finger_offset(0.01), [0.0, 0.01, 0.06], atol=1e-12)
    np.testing.assert_allclose(finger_offset(0.035), [0.0, 0.035, 0.06], atol=1e-12)


def test_tool_and_sensor_offsets_are_frames_at_their_offsets_at_every_pose():
    cfg = load_slave_config(NEW_ARM)
    model = slave_model(cfg)
    data = model.model.createData()
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(model.limits.position_min_rad, model.limits.position_max_rad)
        pin.framesForwardKinematics(model.model, data, q)
        for role, offset in (("tool", cfg.robot.tool_offset), ("sensor", cfg.robot.sensor_offset)):
            parent = data.oMf[model.model.getFrameId(offset.parent_frame)]
            expected = parent * pin.SE3(pin.rpy.rpyToMatrix(*offset.rpy_rad), np.array(offset.xyz_m))
            placed = data.oMf[model.frame_id(role)]
            np.testing.assert_allclose(placed.homogeneous, expected.homogeneous, atol=1e-12)


def test_a_rotated_offset_follows_the_urdf_rpy_convention():
    table = slave_table(NEW_ARM)
    table["robot"]["tool_offset"]["rpy_rad"] = [0.0, 0.0, 0.5]
    model = slave_model(load_slave_config(NEW_ARM, table))
    placement = model.model.frames[model.frame_id("tool")].placement
    parent = model.model.frames[model.model.getFrameId("gripper_base_link")].placement
    R = parent.rotation.T @ placement.rotation
    np.testing.assert_allclose(R, [[np.cos(0.5), -np.sin(0.5), 0.0], [np.sin(0.5), np.cos(0.5), 0.0], [0, 0, 1]],
                               atol=1e-12)


@pytest.mark.parametrize("change, message", [
    (lambda r: r["tool_offset"].update(parent_frame="nowhere"), "parent_frame 'nowhere' of frame 'tcp' is not in the URDF"),
    (lambda r: r.update(tool_frame="arm_flange"), "frame 'arm_flange' is in the URDF already"),
])
def test_a_bad_offset_is_refused_naming_the_frame(change, message):
    table = slave_table(NEW_ARM)
    change(table["robot"])
    with pytest.raises(ConfigError, match=message):
        load_slave_config(NEW_ARM, table)


# --- array lengths -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("change, message", [
    (lambda r: r.update(home_q_rad=[0.0] * 6), r"robot\.home_q_rad: 6 elements found, 7 wanted$"),
    (lambda r: r.update(joints=r["joints"][:6]), r"robot\.joints: 6 elements found, 7 wanted$"),
])
def test_an_array_of_the_wrong_length_is_one_line_with_both_lengths(change, message):
    table = slave_table()
    change(table["robot"])
    with pytest.raises(ConfigError, match=message) as info:
        load_slave_config(SHIPPED_SLAVE, table)
    assert "\n" not in str(info.value) and "{" not in str(info.value)  # no dump of the array


# --- gains against the arm's inertia -----------------------------------------------------------------------


def test_damping_too_large_for_a_light_wrist_is_warned_and_the_run_it_warns_of_diverges():
    """The iiwa-like test arm has no rotor inertia: with the default gains its wrist's D T / M is 4.65 and the
    simulated arm diverges (the slave faults as its wrist leaves the following-error window, before a joint
    limit); with a fifth of the damping it is 0.93, not warned, and tracks."""
    from teleop.errors import RunAborted
    from teleop.schema import build
    from teleop.rt.lockstep import LockstepSimulation
    from teleop.sim_hw.scenarios import free_space
    from teleop.sim_hw.sim_config import SimConfig

    iiwa = MODELS / "iiwa_like7.toml"
    master = load_master_config(ROOT / "config" / "master.toml")
    sim = build(SimConfig, read_toml(ROOT / "config" / "sim.toml"), "sim.toml")
    results = {}
    for scale in (1.0, 0.2):
        table = slave_table(iiwa)
        table["stiffness_control"] = {"damping": [scale * d for d in (80.0, 80.0, 80.0, 3.0, 3.0, 3.0, 1.0)]}
        warnings = []
        cfg = load_slave_config(iiwa, table, warnings)
        simulation = LockstepSimulation(master, cfg, sim, free_space())
        try:
            rec = simulation.run(800)
        except RunAborted as exc:  # the plant itself diverged after the fault
            rec = exc.record
        faults = simulation.faults()
        running = rec.slave_state == 3  # ENGAGED: before any fault
        error_m = np.linalg.norm(rec.slave_p_tool_m - rec.slave_p_desired_m, axis=1)[running].max()
        results[scale] = ([w for w in warnings if w.startswith("stiffness_control.damping")], faults, error_m)
    (warned,), faults, error_m = results[1.0]
    assert "D T / M = 4.65 at the home pose, mostly joint a7" in warned
    # the diverging wrist leaves its following-error window (a fault before it reaches a joint limit)
    assert faults and faults[0]["side"] == "slave" and "from its reference" in faults[0]["message"], faults
    assert results[0.2][0] == [] and results[0.2][1] == [] and results[0.2][2] < 1e-3


def test_a_safe_state_damping_the_lightest_joint_cannot_take_is_warned():
    """The safe state's joint damping through the same sampled-damping check: the shipped arm takes its 8 N m s/rad
    (D T / M = 0.73 on its wrist), 20 would be 1.82; the iiwa-like arm without rotor inertia cannot take 8."""
    shipped = ROOT / "config" / "slave.toml"
    warnings = []
    load_slave_config(shipped, None, warnings)
    assert not [w for w in warnings if w.startswith("safe_state")]
    table = slave_table(shipped)
    table["safe_state"] = {"damping_n_m_s_per_rad": 20.0}
    warnings = []
    load_slave_config(shipped, table, warnings)
    (line,) = [w for w in warnings if w.startswith("safe_state")]
    assert "D T / M = 1.82" in line and "wrist_3" in line
    warnings = []
    load_slave_config(MODELS / "iiwa_like7.toml", None, warnings)
    assert any(w.startswith("safe_state.damping_n_m_s_per_rad gives D T / M = ") for w in warnings)
