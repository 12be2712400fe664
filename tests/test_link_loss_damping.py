"""The link-loss reaction's damping in the slave's law: it adds -d dq to the joint torques, nothing else."""

from pathlib import Path

import numpy as np

from teleop.controllers.models import slave_model
from teleop.controllers.slave_pipeline import SlavePipeline
from teleop.rt.config import load_slave_config

ROOT = Path(__file__).resolve().parents[1]


def test_added_damping_opposes_the_joint_velocity_by_d_dq():
    cfg = load_slave_config(ROOT / "config/slave.toml")
    model = slave_model(cfg)
    plain, damped = SlavePipeline(cfg, model), SlavePipeline(cfg, model)
    q = plain.q_d.copy()
    dq = np.linspace(-0.02, 0.02, 7)  # small: no torque limit or slew limit comes into play
    a = plain.step(q, dq, np.zeros(6), None)
    b = damped.step(q, dq, np.zeros(6), None, damping_n_m_s_per_rad=3.0)
    assert a.clipped == 0 and b.clipped == 0
    assert np.allclose(b.torque_nm - a.torque_nm, -3.0 * dq, atol=1e-12)
    assert np.array_equal(a.q_d_rad, b.q_d_rad)  # the reference is untouched
    c = SlavePipeline(cfg, model).step(q, dq, np.zeros(6), None, damping_n_m_s_per_rad=0.0)
    assert np.array_equal(c.torque_nm, a.torque_nm)  # zero damping is the law as it was, bit for bit
