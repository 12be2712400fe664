"""The slave models (the S-R-S reconstruction and a different 7-DoF arm configured alike) and their kinematics:
paper figures, valid inertias, frames from config, and every Jacobian against central finite differences."""

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.slave_kinematics import SlaveKinematics
from teleop.controllers.swivel import swivel_angle, wrap_angle
from teleop.errors import ConfigError
from teleop.rt.config import load_slave_config, read_toml

ROOT = Path(__file__).resolve().parent.parent
MAIN_CONFIG = ROOT / "config" / "slave.toml"
OTHER_CONFIG = ROOT / "tests" / "models" / "iiwa_like7.toml"
CONFIGS = {"srs7": MAIN_CONFIG, "iiwa_like7": OTHER_CONFIG}


@pytest.fixture(scope="module", params=sorted(CONFIGS))
def kin(request):
    return SlaveKinematics.from_config(load_slave_config(CONFIGS[request.param]))


@pytest.fixture(scope="module")
def main_kin():
    return SlaveKinematics.from_config(load_slave_config(MAIN_CONFIG))


@pytest.fixture(scope="module")
def other_kin():
    return SlaveKinematics.from_config(load_slave_config(OTHER_CONFIG))


def random_configurations(kin, rng, n, margin=0.1):
    return [rng.uniform(kin.q_min + margin, kin.q_max - margin) for _ in range(n)]


def finite_difference_jacobian(kin, q, h=1e-6):
    """(7, 7) central differences of [p, orientation, psi]; orientation as the world rotation vector."""
    jac = np.empty((7, 7))
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = h
        p_plus, q_plus, psi_plus = kin.forward(q + dq)
        p_minus, q_minus, psi_minus = kin.forward(q - dq)
        jac[:3, i] = (p_plus - p_minus) / (2 * h)
        jac[3:6, i] = quat.error_vector(q_plus, q_minus) / (2 * h)
        jac[6, i] = wrap_angle(psi_plus - psi_minus) / (2 * h)
    return jac


# --- the main slave: the paper's figures ---------------------------------------------------------------------


def test_main_slave_weighs_13_5_kg(main_kin):
    assert main_kin.robot.total_mass_kg == pytest.approx(13.5, abs=1e-9)


def test_main_slave_reach_shoulder_to_jr3_is_0_86_m_when_stretched(main_kin):
    stretched = np.zeros(7)  # the elbow limit excludes it; the geometry does not
    s, e, w = main_kin.points(stretched)
    jr3 = main_kin.frame_position(stretched, "sensor")
    tool = main_kin.frame_position(stretched, "tool")
    assert np.linalg.norm(jr3 - s) == pytest.approx(0.86, abs=1e-12)
    assert np.linalg.norm(e - s) == pytest.approx(0.40, abs=1e-12)
    assert np.linalg.norm(w - e) == pytest.approx(0.39, abs=1e-12)
    assert np.linalg.norm(jr3 - w) == pytest.approx(0.07, abs=1e-12)
    assert np.linalg.norm(tool - jr3) == pytest.approx(0.12, abs=1e-12)


def test_main_slave_shoulder_is_mounted_0_5_m_above_the_base(main_kin):
    s, _, _ = main_kin.points(np.zeros(7))
    np.testing.assert_allclose(s, [0.0, 0.0, 0.5], atol=1e-15)


def test_main_slave_urdf_limits_agree_with_config_and_exclude_the_stretched_elbow(main_kin):
    model = main_kin.robot.model
    np.testing.assert_allclose(model.lowerPositionLimit, main_kin.q_min, atol=1e-12)
    np.testing.assert_allclose(model.upperPositionLimit, main_kin.q_max, atol=1e-12)
    elbow = [j.name for j in main_kin.robot.joints].index("elbow")
    assert main_kin.q_min[elbow] > 0.0


def test_main_slave_joint_names_are_the_configured_ones(main_kin):
    assert [main_kin.robot.model.names[i] for i in range(1, 8)] == [
        "shoulder_1", "shoulder_2", "shoulder_3", "elbow", "wrist_1", "wrist_2", "wrist_3"
    ]


# --- both models ----------------------------------------------------------------------------------------------


def test_inertias_are_physically_valid(kin):
    model = kin.robot.model
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        assert inertia.mass > 0
        principal = np.linalg.eigvalsh(inertia.inertia)  # about the centre of mass
        assert principal.min() > 0
        a, b, c = principal
        assert a + b >= c - 1e-12 and a + c >= b - 1e-12 and b + c >= a - 1e-12  # triangle inequality


def test_the_other_model_differs_in_names_axes_lengths_and_masses(main_kin, other_kin):
    robot = other_kin.robot
    assert [j.name for j in robot.joints] == ["a1", "a2", "a3", "a4", "a5", "a6", "a7"]
    assert robot.total_mass_kg == pytest.approx(17.0)
    assert robot.model.frames[robot.frame_id("shoulder")].parentJoint != 0  # S hangs on a moving link
    axes = [robot.model.joints[i].shortname() for i in range(1, 8)]
    main_axes = [main_kin.robot.model.joints[i].shortname() for i in range(1, 8)]
    assert axes != main_axes  # -y elbow (a JointModelRevoluteUnaligned) instead of y
    s, e, w = other_kin.points(np.zeros(7))
    assert np.linalg.norm(e - s) == pytest.approx(math.hypot(0.42, 0.015), abs=1e-12)  # elbow offset
    assert other_kin.evaluate(np.zeros(7)).elbow_offset_m == pytest.approx(0.015, abs=1e-12)  # not on S-W at 0


def test_shoulder_and_wrist_are_spherical_and_segments_rigid(kin):
    """S does not move with the shoulder joints, W not with the wrist joints; |S-E| and |E-W| are constant."""
    rng = np.random.default_rng(20)
    q0 = random_configurations(kin, rng, 1)[0]
    s0, e0, w0 = kin.points(q0)
    for q in random_configurations(kin, rng, 30):
        s, e, w = kin.points(q)
        assert np.linalg.norm(e - s) == pytest.approx(np.linalg.norm(e0 - s0), abs=1e-12)
        assert np.linalg.norm(w - e) == pytest.approx(np.linalg.norm(w0 - e0), abs=1e-12)
        np.testing.assert_allclose(s, s0, atol=1e-12)
        q_wrist = q0.copy()
        q_wrist[4:] = q[4:]
        np.testing.assert_allclose(kin.points(q_wrist)[2], w0, atol=1e-12)


def test_augmented_jacobian_matches_central_differences(kin):
    rng = np.random.default_rng(21)
    checked = 0
    for q in random_configurations(kin, rng, 60):
        state = kin.evaluate(q)
        if state.swivel_distance_m < 0.02:  # psi's gradient is steep there; differences lose accuracy
            continue
        checked += 1
        fd = finite_difference_jacobian(kin, q)
        scale = max(1.0, np.abs(fd).max())
        np.testing.assert_allclose(state.jacobian, fd, atol=2e-7 * scale)
        np.testing.assert_allclose(state.jacobian_tool, fd[:6], atol=2e-7)
    assert checked >= 50


def test_tool_jacobian_is_pinocchios_world_aligned_frame_jacobian(kin):
    rng = np.random.default_rng(22)
    robot = kin.robot
    for q in random_configurations(kin, rng, 10):
        state = kin.evaluate(q)
        expected = pin.computeFrameJacobian(
            robot.model, robot.data, q, robot.frame_id("tool"), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        np.testing.assert_allclose(state.jacobian_tool, expected, atol=1e-14)


def test_evaluate_and_forward_agree(kin):
    rng = np.random.default_rng(23)
    for q in random_configurations(kin, rng, 20):
        state = kin.evaluate(q)
        p, q_tool, psi = kin.forward(q)
        np.testing.assert_allclose(state.p_world_tool, p, atol=1e-15)
        np.testing.assert_allclose(state.q_world_tool, q_tool, atol=1e-15)
        assert state.psi == pytest.approx(psi, abs=1e-15)
        assert state.q_world_tool[0] >= 0.0
        assert abs(np.linalg.norm(state.q_world_tool) - 1.0) < 1e-14


def test_evaluate_returns_arrays_it_owns(kin):
    """Results must survive the next FK pass (Pinocchio's placements are views into its data)."""
    rng = np.random.default_rng(24)
    qa, qb = random_configurations(kin, rng, 2)
    a = kin.evaluate(qa)
    kept = (a.p_world_tool.copy(), a.q_world_tool.copy(), a.jacobian.copy())
    kin.evaluate(qb)
    kin.forward(qb)
    np.testing.assert_array_equal(a.p_world_tool, kept[0])
    np.testing.assert_array_equal(a.q_world_tool, kept[1])
    np.testing.assert_array_equal(a.jacobian, kept[2])


def test_psi_follows_the_elbow_swivel_about_s_w(kin):
    """Swivelling E about S-W by an angle (the self-motion) changes psi by that angle."""
    rng = np.random.default_rng(25)
    for q in random_configurations(kin, rng, 20):
        s, e, w = kin.points(q)
        psi = kin.forward(q)[2]
        axis = (w - s) / np.linalg.norm(w - s)
        angle = rng.uniform(-1, 1)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k
        moved = swivel_angle(tuple(s), tuple(s + rot @ (e - s)), tuple(w), kin.reference_vector)
        assert wrap_angle(moved - psi - angle) == pytest.approx(0.0, abs=1e-10)


# --- configuration errors -------------------------------------------------------------------------------------


@pytest.mark.parametrize("key", ["tool_frame", "elbow_frame", "shoulder_frame", "wrist_frame", "sensor_frame"])
@pytest.mark.parametrize("config", sorted(CONFIGS))
def test_a_frame_missing_from_the_urdf_is_refused_at_load_naming_it(config, key):
    table = read_toml(CONFIGS[config])
    table["robot"][key] = "no_such_frame"
    role = key.removesuffix("_frame")
    with pytest.raises(ConfigError, match=f"{role} frame 'no_such_frame' is not in the URDF"):
        load_slave_config(CONFIGS[config], table)


def test_a_zero_swivel_reference_vector_is_refused():
    table = read_toml(MAIN_CONFIG)
    table["swivel"]["reference_vector"] = [0.0, 0.0, 0.0]
    with pytest.raises(ConfigError, match="reference_vector"):
        SlaveKinematics.from_config(load_slave_config(MAIN_CONFIG, table))
