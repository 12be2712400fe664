"""The new user's arm (tests/models/srs_gripper7.*): a plain S-R-S URDF with a gripper, made the slave by config
alone (frames found by `config frames`, fingers locked, sensor and tool as offsets), runs the simulation."""

from pathlib import Path

import numpy as np

from teleop.rt.config import load_master_config, load_slave_config, read_toml
from teleop.schema import build
from teleop.rt.lockstep import LockstepSimulation
from teleop.sim_hw.metrics import summarize
from teleop.sim_hw.scenarios import free_space
from teleop.sim_hw.sim_config import SimConfig

ROOT = Path(__file__).resolve().parents[1]


def test_the_new_arm_tracks_free_space_within_a_millimetre():
    master = load_master_config(ROOT / "config" / "master.toml")
    slave = load_slave_config(ROOT / "tests" / "models" / "srs_gripper7.toml")
    sim = build(SimConfig, read_toml(ROOT / "config" / "sim.toml"), "sim.toml")
    simulation = LockstepSimulation(master, slave, sim, free_space())
    rec = simulation.run(3000)  # rest, then the first 8 cm stroke along x
    r = summarize(rec, simulation.R_slave_master, simulation.period_s)
    moved_m = np.linalg.norm(rec.slave_p_tool_m[-1] - rec.slave_p_tool_m[0])
    assert moved_m > 0.05  # it followed the stroke
    assert r["free_space_s"] > 2.0 and r["position_max_mm"] < 1.0 and r["orientation_rms_deg"] < 0.5
