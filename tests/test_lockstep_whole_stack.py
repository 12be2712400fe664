"""The whole stack in lockstep on the virtual clock: both cores through their real HAL (RobotHardware over the I/O
board on loopback UDP, or CAN on python-can's virtual bus) against the in-process device simulators, the link
carrying packet bytes, an injected device fault; bit-for-bit repeatable for a seed, in one process and in two."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from teleop.controllers.node_state import NodeState
from teleop.drivers.hardware_config import FaultConfig
from teleop.rt.config import load_master_config, load_slave_config, read_toml
from teleop.rt.lockstep import LockstepSimulation
from teleop.rt.lockstep_parallel import run_parallel
from teleop.schema import build
from teleop.sim_hw.scenarios import free_space
from teleop.sim_hw.sim_config import SimConfig

ROOT = Path(__file__).resolve().parents[1]
MASTER = load_master_config(ROOT / "config" / "master.toml")
SLAVE = load_slave_config(ROOT / "config" / "slave.toml")
SIM = build(SimConfig, read_toml(ROOT / "config" / "sim.toml"), "config/sim.toml")
CYCLES = 500
FAULT_S = 0.3
FAULT_JOINTS = {"io_board": "elbow", "can": "elbow"}
# how each transport reports the amplifier fault: the board's status bit, the drive's EMCY
FAULT_TEXT = {"io_board": "amplifier fault", "can": "EMCY 0x5000"}


def run(kind: str, processes: int, seed: int = 4):
    faults = (FaultConfig(kind="amplifier_fault", target=FAULT_JOINTS[kind], at_s=FAULT_S),)
    sim = replace(SIM, hardware=kind, seed=seed, slave_faults=faults)
    simulation = LockstepSimulation(MASTER, SLAVE, sim, free_space())
    try:
        rec = simulation.run(CYCLES) if processes == 1 else run_parallel(simulation, CYCLES)
    finally:
        simulation.close()
    return simulation, rec


@pytest.fixture(scope="module", params=["io_board", "can"])
def runs(request):
    kind = request.param
    return kind, run(kind, 1), run(kind, 1), run(kind, 2)


def test_the_whole_stack_repeats_bit_for_bit_in_one_process_and_in_two(runs):
    _, (sim_a, a), (_, b), (sim_c, c) = runs
    assert a.equal(b), a.first_difference(b)
    assert a.equal(c), a.first_difference(c)
    assert sim_a.events == sim_c.events


def test_the_cores_come_up_through_the_hal_and_engage(runs):
    _, (simulation, rec), _, _ = runs
    # CONFIGURED until the amplifiers report enabled, then both sides run and the slave follows the master
    assert rec.master_state[0] == NodeState.CONFIGURED and rec.slave_state[0] == NodeState.CONFIGURED
    engaged = np.flatnonzero(rec.slave_state == NodeState.ENGAGED)
    assert engaged.size and engaged[0] < 20
    before = slice(engaged[0] + 50, int(FAULT_S * 1000))
    error_m = np.linalg.norm(rec.slave_p_tool_m[before] - rec.slave_p_desired_m[before], axis=1)
    assert error_m.max() < 2e-3  # tracking through encoder counts, currents and the JR3's counts
    assert np.all(np.isfinite(rec.master_q_rad)) and np.all(np.isfinite(rec.slave_q_rad))


def test_an_injected_device_fault_moves_the_slave_to_fault_in_the_cycle_the_hal_sees_it(runs):
    kind, (simulation, rec), _, _ = runs
    faults = simulation.faults()
    assert len(faults) == 1 and faults[0]["side"] == "slave"
    assert FAULT_JOINTS[kind] in faults[0]["message"] and FAULT_TEXT[kind] in faults[0]["message"]
    k = int(round(faults[0]["t_s"] * 1000))
    assert FAULT_S * 1000 <= k <= FAULT_S * 1000 + 3  # within the cycles the device needs to report it
    assert np.all(rec.slave_state[k:] == NodeState.FAULT) and np.all(rec.slave_state[:k] != NodeState.FAULT)
    # the run goes on; the master is not faulted, displays nothing of the faulted slave
    assert len(rec) == CYCLES and np.all(rec.master_state != NodeState.FAULT)
    assert not rec.master_wrench_displayed[k + 5:].any()
    # the HAL removed power at the device fault (its documented reaction, drivers/robot_hardware.py): the slave's
    # motor currents are off though its core asks for the hold
    assert simulation.slave_core.state == NodeState.FAULT
    assert np.abs(simulation.slave_plant.current_a).max() < 1e-6 and np.abs(rec.slave_current_a[-1]).max() > 0.1
