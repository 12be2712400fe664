"""The operator's elbow for psi, end to end in the lockstep simulation: the scripted arm's tracker datagrams
through the master's driver and OperatorSwivel, psi in the command packets, the slave's elbow following through
configuration control while the tool stays put, and nothing jumping or faulting near the swivel singularity."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from teleop.rt import cli
from teleop.rt.config import load_slave_config

ROOT = Path(__file__).resolve().parents[1]
SLAVE = load_slave_config(ROOT / "config/slave.toml")
MASTER_RATE_RAD_S = 3.0  # config/master.toml elbow.max_rate_rad_s


def sim(tmp_path, capsys, *extra):
    code = cli.main(["sim", "elbow-swing", "--json", "--no-recording", "--processes", "1", "--out", str(tmp_path),
                     "--master", str(ROOT / "config/master.toml"), "--slave", str(ROOT / "config/slave.toml"),
                     "--sim", str(ROOT / "config/sim.toml"), *extra])
    return code, json.loads(capsys.readouterr().out)


def _step_bound_deg(rate_rad_s: float) -> float:
    return math.degrees(rate_rad_s * 1e-3) + 1e-9


def test_engaging_and_the_first_swing_follow_the_operators_elbow(tmp_path, capsys):
    """3.5 s: the engage slew of 10 deg and the swing to +50 deg with the hand held still."""
    code, r = sim(tmp_path, capsys, "--duration", "3.5")
    assert code == 0 and r["faults"] == []
    assert r["elbow_rms_deg"] <= 3.5 and r["elbow_max_deg"] <= 7.0
    assert r["tool_motion_max_mm"] <= 0.5
    assert r["psi_target_step_max_deg"] <= _step_bound_deg(SLAVE.swivel.max_rate_rad_s)
    assert r["psi_held_s"] == 0.0  # far from the singularity so far


@pytest.mark.slow
def test_elbow_swing_figures(tmp_path, capsys):
    """The whole scenario: +-40 deg swings, then the wrist 1.5 cm from the operator's swivel singularity."""
    code, r = sim(tmp_path, capsys)
    assert code == 0 and r["faults"] == []
    assert r["elbow_rms_deg"] <= 3.0 and r["elbow_max_deg"] <= 6.0
    assert r["tool_motion_max_mm"] <= 0.5
    assert r["operator_swivel_distance_min_mm"] < 30.0  # the run went into the singular region ...
    assert r["psi_held_s"] >= 1.0  # ... and the master held psi there
    assert r["psi_sent_step_max_deg"] <= _step_bound_deg(MASTER_RATE_RAD_S)  # never a jump, sent or followed
    assert r["psi_target_step_max_deg"] <= _step_bound_deg(SLAVE.swivel.max_rate_rad_s)
    assert r["position_max_mm"] <= 3.0  # the tool tracks the master throughout, the near-singular pass included


def test_two_processes_give_the_same_elbow_record_bit_for_bit():
    """The master half (arm, tracker, driver, swivel) in its own process fills the same columns."""
    import dataclasses

    from teleop.rt.config import load_master_config, read_toml
    from teleop.rt.lockstep import LockstepSimulation
    from teleop.rt.lockstep_parallel import run_parallel
    from teleop.schema import build
    from teleop.sim_hw.scenarios import elbow_swing
    from teleop.sim_hw.sim_config import SimConfig

    master = load_master_config(ROOT / "config/master.toml")
    sim = build(SimConfig, read_toml(ROOT / "config/sim.toml"), "config/sim.toml")
    sim = dataclasses.replace(sim, seed=7, link=dataclasses.replace(sim.link, loss_probability=0.05, delay_cycles=2))
    a = LockstepSimulation(master, SLAVE, sim, elbow_swing()).run(1200)
    b = run_parallel(LockstepSimulation(master, SLAVE, sim, elbow_swing()), 1200)
    assert a.equal(b), a.first_difference(b)
    sent = a.master_psi_sent_rad
    assert sent[~(sent != sent)].size > 1000  # psi was sent (not NaN) nearly every cycle


def test_a_master_elbow_section_that_disagrees_with_the_slave_is_refused():
    import dataclasses

    from teleop.errors import ConfigError
    from teleop.rt.config import load_master_config
    from teleop.rt.lockstep_elbow import check_elbow_configs

    master = load_master_config(ROOT / "config/master.toml")
    check_elbow_configs(master, SLAVE)  # the shipped pair agrees
    tilted = dataclasses.replace(master, elbow=dataclasses.replace(master.elbow, reference_vector_slave=(0, 1, 1)))
    with pytest.raises(ConfigError, match=r"elbow\.reference_vector_slave = \[0, 1, 1\].*swivel\.reference_vector"):
        check_elbow_configs(tilted, SLAVE)
    turned = dataclasses.replace(master, elbow=dataclasses.replace(master.elbow, rotation_slave_master=(0, 0, 0.5)))
    with pytest.raises(ConfigError, match=r"rotation_slave_master"):
        check_elbow_configs(turned, SLAVE)
