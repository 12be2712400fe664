"""The ViSHaRD10 URDF: it loads through the config, has Table 1's geometry, 24 kg of valid inertias, config's limits."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from teleop.controllers.models import master_model
from teleop.controllers.vishard10_kinematics import ViSHaRD10Kinematics
from teleop.controllers.vishard10_structure import ViSHaRD10Geometry
from teleop.rt.config import load_master_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "master.toml"
URDF = ROOT / "teleop" / "models" / "vishard10.urdf"


@pytest.fixture(scope="module")
def cfg():
    return load_master_config(CONFIG)


@pytest.fixture(scope="module")
def robot(cfg):
    return master_model(cfg)


def _floats(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split()])


def _links_with_inertia():
    root = ET.parse(URDF).getroot()
    return [link for link in root.findall("link") if link.find("inertial") is not None]


def test_loads_through_config_with_joints_q1_to_q10_and_frames_handle_and_jr3(cfg, robot):
    assert [robot.model.names[i] for i in range(1, robot.model.njoints)] == [f"q{i}" for i in range(1, 11)]
    assert robot.n == 10
    assert robot.model.frames[robot.frame_id("handle")].name == "handle"
    assert robot.model.frames[robot.frame_id("sensor")].name == "jr3"
    assert cfg.robot.urdf == str(URDF)


def test_file_says_it_is_a_reconstruction_and_names_its_sources():
    head = URDF.read_text()[:2000]
    assert "RECONSTRUCTION" in head
    assert "Table 1" in head and "DESIGN.md" in head


def test_link_lengths_are_those_of_table_1(robot):
    g = ViSHaRD10Geometry.from_model(robot)
    assert (g.l1, g.l3, g.l5h, g.l5v, g.l6, g.l8) == pytest.approx((0.25, 0.25, 0.47, 0.71, 0.212, 0.47), abs=1e-12)


def test_handle_and_jr3_frames_sit_at_the_q10_body_origin(robot):
    for role in ("handle", "sensor"):
        frame = robot.model.frames[robot.frame_id(role)]
        assert robot.model.names[frame.parentJoint] == "q10"
        np.testing.assert_allclose(frame.placement.homogeneous, np.eye(4), atol=1e-12)


def test_moving_parts_weigh_24_kg(robot):
    assert robot.total_mass_kg == pytest.approx(24.0, abs=1e-6)
    assert robot.model.inertias[0].mass == 0.0  # nothing of the fixed base is counted as moving
    links = {link.get("name"): float(link.find("inertial/mass").get("value")) for link in _links_with_inertia()}
    assert sum(links.values()) == pytest.approx(24.0, abs=1e-6)


def test_scara_links_are_heavier_near_the_base_and_the_gimbal_is_light():
    mass = {link.get("name"): float(link.find("inertial/mass").get("value")) for link in _links_with_inertia()}
    scara = [mass[f"link{i}"] for i in range(1, 5)]
    assert scara == sorted(scara, reverse=True)
    assert mass["link9"] + mass["link10"] < 0.05 * 24.0


def _principal_moments(inertia: np.ndarray) -> np.ndarray:
    return np.linalg.eigvalsh(0.5 * (inertia + inertia.T))


def _assert_physical(name: str, mass: float, inertia: np.ndarray):
    assert mass > 0.0, name
    moments = _principal_moments(inertia)
    assert moments.min() > 0.0, f"{name}: inertia not positive definite: {moments}"
    a, b, c = moments
    # triangle inequality of the principal moments (with a rounding allowance)
    assert a + b >= c * (1 - 1e-9) and a + c >= b * (1 - 1e-9) and b + c >= a * (1 - 1e-9), name


def _solid_inertia(geometry: ET.Element, mass: float) -> np.ndarray:
    box = geometry.find("box")
    if box is not None:
        sx, sy, sz = _floats(box.get("size"))
        return np.diag([sy * sy + sz * sz, sx * sx + sz * sz, sx * sx + sy * sy]) * mass / 12.0
    cyl = geometry.find("cylinder")
    r, h = float(cyl.get("radius")), float(cyl.get("length"))
    side = mass * (3 * r * r + h * h) / 12.0
    return np.diag([side, side, mass * r * r / 2.0])


@pytest.mark.parametrize("link", _links_with_inertia(), ids=lambda link: link.get("name"))
def test_every_link_inertia_is_that_of_its_solid_and_physically_valid(link):
    inertial = link.find("inertial")
    mass = float(inertial.find("mass").get("value"))
    i = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
    inertia = np.array(
        [[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]]
    )
    _assert_physical(link.get("name"), mass, inertia)
    visual = link.find("visual")
    # the inertia is that of the drawn solid, about the same centre and axes
    assert inertial.find("origin").attrib == visual.find("origin").attrib
    np.testing.assert_allclose(inertia, _solid_inertia(visual.find("geometry"), mass), rtol=1e-8, atol=1e-12)


def test_every_body_of_the_loaded_model_is_physically_valid(robot):
    # the bodies Pinocchio builds (fixed children merged into their parent) must be valid too
    for i in range(1, robot.model.njoints):
        inertia = robot.model.inertias[i]
        _assert_physical(robot.model.names[i], inertia.mass, inertia.inertia)


def test_urdf_limits_are_those_of_the_config(cfg, robot):
    joints = cfg.robot.joints
    np.testing.assert_allclose(robot.model.lowerPositionLimit, [j.position_min_rad for j in joints])
    np.testing.assert_allclose(robot.model.upperPositionLimit, [j.position_max_rad for j in joints])
    np.testing.assert_allclose(robot.model.effortLimit, [j.torque_limit_nm for j in joints])
    np.testing.assert_allclose(robot.model.velocityLimit, [j.velocity_limit_rad_s for j in joints])


def test_gravity_loads_only_the_joints_with_horizontal_axes(robot):
    # q1..q5 and q10 turn about the vertical: gravity cannot load them; q6..q8 carry the hanging arm
    tau = robot.gravity_torque(ViSHaRD10Kinematics(robot).home_q())
    np.testing.assert_allclose(tau[[0, 1, 2, 3, 4, 9]], 0.0, atol=1e-9)
    assert abs(tau[5]) > 1.0
    assert np.all(np.abs(tau) < robot.model.effortLimit)  # the drives can hold the arm
