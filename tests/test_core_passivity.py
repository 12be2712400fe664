"""Each core holds its side's passivity layer: it takes the peer's energy from every valid message, sends its own
in every message (monotone, whatever the state), and records the channel."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from core_helpers import configs, engage_requests, home_q, make_core, peer_for, sensing
from teleop.controllers.side_io import CoreRequests


def _with_energy(message, energy):
    return message._replace(energy_in_j=np.array(energy, dtype=float))


@pytest.mark.parametrize("side", ["master", "slave"])
def test_core_takes_the_peers_energy_and_records_its_passivity_channel(side):
    core = make_core(side, passivity=dataclasses.replace(configs()[0].passivity, enabled=True))
    q = home_q(core)
    core.configure(sensing(0, q))
    peer = peer_for(core)
    out = None
    for k, e in enumerate((0.1, 0.3, 0.2)):  # the third is older (reordered): the largest stays
        out = core.step(sensing(k + 1, q), _with_energy(peer, np.full(6, e)), engage_requests(core))
    assert np.array_equal(out.record[f"/{side}/passivity:peer_energy_in_j"], np.full(6, 0.3))
    observed = out.record[f"/{side}/passivity:observed_j"]
    assert np.all(observed <= 0.3) and np.all(np.isfinite(observed))
    assert np.array_equal(out.message.energy_in_j, core.pipeline.passivity.observer.energy_in_array())


@pytest.mark.parametrize("side", ["master", "slave"])
def test_energy_sent_stays_monotone_through_a_fault_and_the_safe_state(side):
    core = make_core(side)
    q = home_q(core)
    core.configure(sensing(0, q))
    layer = core.pipeline.passivity
    layer.observer.energy_in_j[:] = [0.5] * 6  # as if the port had taken in energy before
    out = core.step(sensing(1, q, fault="amplifier 3 fault"), peer_for(core), CoreRequests())
    assert out.state.name == "FAULT"
    assert np.array_equal(out.message.energy_in_j, np.full(6, 0.5))  # never back to 0: the peer keeps the largest
    assert out.record[f"/{side}/passivity:dissipated_power_w"] == 0.0
