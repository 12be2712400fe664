"""RobotModel: URDF + config joined; the drives' reflected rotor inertia is part of M(q)."""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from teleop.controllers.models import master_model, slave_model
from teleop.controllers.robot_model import RobotModel
from teleop.errors import ModelError
from teleop.rt.config import load_master_config, load_slave_config

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("load,build", [(load_master_config, master_model), (load_slave_config, slave_model)])
def test_reflected_rotor_inertia_is_in_the_mass_matrix(load, build):
    cfg = load(ROOT / "config" / ("master.toml" if build is master_model else "slave.toml"))
    robot = build(cfg)
    expected = np.array([j.gear_ratio**2 * j.rotor_inertia_kg_m2 for j in cfg.robot.joints])
    np.testing.assert_allclose(robot.model.armature, expected)
    bare = pin.buildModelFromUrdf(cfg.robot.urdf)
    q = pin.neutral(bare)
    M_bare = pin.crba(bare, bare.createData(), q)
    M = pin.crba(robot.model, robot.model.createData(), q)
    np.testing.assert_allclose(np.diag(M) - np.diag(M_bare), expected, rtol=1e-12)
    # and RNEA, which the laws use, accounts for it as well
    a = np.ones(robot.n)
    zero = np.zeros(robot.n)
    np.testing.assert_allclose(pin.rnea(robot.model, robot.data, q, zero, a) - pin.rnea(bare, bare.createData(), q, zero, a),
                               expected, rtol=1e-12)


def test_config_joint_names_must_match_the_urdf():
    cfg = load_slave_config(ROOT / "config/slave.toml")
    joints = cfg.robot.joints[:6] + (cfg.robot.joints[6].__class__(**{**cfg.robot.joints[6].__dict__, "name": "wrist_9"}),)
    with pytest.raises(ModelError, match="wrist_9"):
        RobotModel(Path(cfg.robot.urdf), joints, {"tool": "tool"})
