"""Graded link loss and the in-memory link of the simulation."""

import numpy as np
import pytest

from teleop.link.freshness import HOLDING, LOST, OK, LinkFreshness
from teleop.sim_hw.memory_link import MemoryLink


def test_lost_link_holds_then_is_lost_then_recovers():
    f = LinkFreshness(hold_cycles=20, fade_cycles=10)
    assert f.state == LOST and f.gain == 0.0  # nothing received yet
    assert f.update(True) == OK and f.gain == 1.0
    states = [f.update(False) for _ in range(40)]
    assert states[:19] == [HOLDING] * 19 and set(states[19:]) == {LOST}
    gains = []
    f2 = LinkFreshness(hold_cycles=20, fade_cycles=10)
    f2.update(True)
    for _ in range(40):
        f2.update(False)
        gains.append(f2.gain)
    assert gains[:19] == [1.0] * 19 and gains[-1] == 0.0
    assert all(a >= b for a, b in zip(gains, gains[1:]))  # the displayed force fades, never jumps back up
    assert f.lost_events == 1
    assert f.update(True) == OK


def test_memory_link_delays_and_keeps_the_newest():
    link = MemoryLink(3, 0.0, np.random.default_rng(0))
    for k in range(5):
        link.send(k, k)
    assert [link.receive(k) for k in range(3)] == [None, None, None]
    assert link.receive(3) == 0
    assert link.receive(10) == 4  # drained: the newest of what arrived
    assert link.receive(11) is None


def test_memory_link_loss_is_seeded():
    def losses(seed):
        link = MemoryLink(1, 0.1, np.random.default_rng(seed))
        got = []
        for k in range(2000):
            link.send(k, k)
            got.append(link.receive(k + 1))
        return got, link.lost

    a, lost_a = losses(7)
    b, lost_b = losses(7)
    assert a == b and lost_a == lost_b
    assert 140 < lost_a < 260


def test_refuses_zero_delay_and_certain_loss():
    with pytest.raises(ValueError, match="delay_cycles"):
        MemoryLink(0, 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="loss_probability"):
        MemoryLink(1, 1.0, np.random.default_rng(0))
