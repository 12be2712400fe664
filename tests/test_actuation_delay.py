"""A node's I/O delays its currents: read at the cycle's start, written at its end, and CiA 402 cyclic synchronous
targets act at the next SYNC, so on hardware the currents answer readings a period or two old. The lockstep
models it (sim.actuation_delay_cycles), and the shipped slave gains hold the aluminium cone through two periods
of it; the gains before (the inner loop's D_k = 400 N s/m) bounced off it (the real-time demo's cone in three
runs of six)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from teleop.controllers.slave_params import SlaveConfig
from teleop.rt.config import load_master_config, load_slave_config, read_toml
from teleop.rt.lockstep import LockstepSimulation, cycles_for
from teleop.schema import build
from teleop.sim_hw.metrics import summarize
from teleop.sim_hw.scenarios import cone_touch
from teleop.sim_hw.sim_config import SimConfig

ROOT = Path(__file__).resolve().parents[1]
MASTER = load_master_config(ROOT / "config/master.toml")
SLAVE = load_slave_config(ROOT / "config/slave.toml")
SIM = build(SimConfig, read_toml(ROOT / "config/sim.toml"), "config/sim.toml")


def _with_inner_damping(slave: SlaveConfig, d_translation: float) -> SlaveConfig:
    sc = slave.stiffness_control
    damping = (d_translation,) * 3 + tuple(sc.damping[3:])
    return dataclasses.replace(slave, stiffness_control=dataclasses.replace(sc, damping=damping))


def test_the_plant_holds_the_currents_of_n_cycles_before():
    sim = LockstepSimulation(MASTER, SLAVE, dataclasses.replace(SIM, actuation_delay_cycles=2), cone_touch())
    given = [np.full(7, float(k)) for k in range(6)]
    held = [sim._delayed("slave", c).copy() for c in given]
    assert [h[0] for h in held] == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]  # the first until two cycles have passed
    given[5][:] = -1.0  # a caller reusing its array changes nothing already handed over
    assert sim._delayed("slave", np.zeros(7))[0] == 4.0
    undelayed = LockstepSimulation(MASTER, SLAVE, SIM, cone_touch())
    c = np.ones(7)
    assert undelayed._delayed("slave", c) is c


@pytest.mark.parametrize("d_translation, stable", [(None, True), (400.0, False)],
                         ids=["shipped gains", "the inner loop's earlier damping"])
def test_the_cone_is_held_stably_with_two_periods_of_actuation_delay(d_translation, stable):
    slave = SLAVE if d_translation is None else _with_inner_damping(SLAVE, d_translation)
    sim = LockstepSimulation(MASTER, slave, dataclasses.replace(SIM, actuation_delay_cycles=2), cone_touch())
    rec = sim.run(cycles_for(cone_touch().duration_s, sim.period_s))
    m = summarize(rec, sim.R_slave_master, sim.period_s)
    assert m["contact_stable"] is stable, m["contact_phases"]
    if stable:
        assert m["contact_phases"][0]["gap_fraction"] == 0.0


def test_through_the_hal_the_knob_counts_the_period_the_hal_path_has_of_its_own():
    """With hardware = 'io_board' the devices answer a cycle's write with the state before the period it drives:
    one period of delay already, so actuation_delay_cycles 0 and 1 run alike there, and 2 adds one."""

    def record(n):
        sim = LockstepSimulation(MASTER, SLAVE, dataclasses.replace(SIM, hardware="io_board",
                                                                    actuation_delay_cycles=n), cone_touch())
        try:
            return sim.run(cycles_for(0.6, sim.period_s))
        finally:
            sim.close()

    zero, one, two = record(0), record(1), record(2)
    assert zero.equal(one), zero.first_difference(one)
    assert not zero.equal(two)
