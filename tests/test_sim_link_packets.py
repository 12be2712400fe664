"""The simulation's links carry the link's packets: the in-memory and the shared-memory link deliver the very
bytes a node would send, psi included, and each side's session counts what the links did."""

import dataclasses
from pathlib import Path

import numpy as np

from link_helpers import make_pair
from teleop.rt.config import load_master_config, load_slave_config, read_toml
from teleop.schema import build
from teleop.rt.lockstep import LockstepSimulation
from teleop.rt.lockstep_parallel import SharedLink
from teleop.sim_hw.memory_link import MemoryLink
from teleop.sim_hw.scenarios import free_space
from teleop.sim_hw.sim_config import SimConfig
from teleop.link.packets import COMMAND_SIZE

ROOT = Path(__file__).resolve().parents[1]


def test_shared_memory_link_carries_the_packet_bytes_psi_included():
    master, slave = make_pair(None)
    link = SharedLink(MemoryLink(1, 0.0, np.random.default_rng(0)), n_cycles=4, packet_size=COMMAND_SIZE)
    p, q, zero = np.array((0.1, -0.2, 0.3)), np.array((0.0, 0.6, 0.0, 0.8)), np.zeros(3)
    sent = bytes(master.encode_command(0, 0, p, q, zero, zero, 0.75, True))
    link.send(0, sent)
    got = link.receive(1)
    assert got == sent
    command = slave.receive(got, 1_000_000).payload
    assert command.psi_rad == 0.75 and command.engage and np.array_equal(command.quat_master, q)


def test_each_side_of_the_simulation_counts_what_its_link_lost():
    sim = build(SimConfig, read_toml(ROOT / "config/sim.toml"), "sim.toml")
    sim = dataclasses.replace(sim, seed=2, link=dataclasses.replace(sim.link, loss_probability=0.1, delay_cycles=2))
    simulation = LockstepSimulation(load_master_config(ROOT / "config/master.toml"),
                                    load_slave_config(ROOT / "config/slave.toml"), sim, free_space())
    n = 300
    simulation.run(n)
    for session, link in ((simulation.session_slave, simulation.link_ms), (simulation.session_master, simulation.link_sm)):
        s = session.stats
        assert s.accepted == link.delivered and s.cycles == n
        # what the receiver has not seen is what the link lost and what is still in flight
        assert link.sent == n and link.lost > 0
        assert s.lost + (s.first_seq - 1) + (n - s.newest_seq) == link.lost + len(link._in_flight)
        assert sum(s.rejected.values()) == 0 and s.duplicate == 0 and s.reordered == 0
        # each side replies in the cycle a packet arrives: every round trip is both delays, on the virtual clock
        assert s.rtt_count > 0 and set(s.rtt_ns().tolist()) == {2 * link.delay_cycles * 1_000_000}
