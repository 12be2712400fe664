"""Graded link loss and the in-memory link of the simulation."""

import numpy as np
import pytest

from teleop.errors import ConfigError
from teleop.controllers.link_loss import DAMPING, HOLDING, LOST, OK, LinkFreshness, LossPolicy
from teleop.sim_hw.memory_link import MemoryLink


def test_lost_link_holds_then_is_lost_then_recovers():
    f = LinkFreshness(stop_cycles=20, fade_cycles=10)
    assert f.state == LOST and f.gain == 0.0  # nothing received yet
    assert f.update(True) == OK and f.gain == 1.0
    states = [f.update(False) for _ in range(40)]
    assert states[:19] == [HOLDING] * 19 and set(states[19:]) == {LOST}
    gains = []
    f2 = LinkFreshness(stop_cycles=20, fade_cycles=10)
    f2.update(True)
    for _ in range(40):
        f2.update(False)
        gains.append(f2.gain)
    assert gains[:19] == [1.0] * 19 and gains[-1] == 0.0
    assert all(a >= b for a, b in zip(gains, gains[1:]))  # the displayed force fades, never jumps back up
    assert f.lost_events == 1
    assert f.update(True) == OK


def test_graded_reaction_holds_then_damps_then_stops_at_the_configured_times():
    policy = LossPolicy(damping_after_ms=10.0, stop_after_ms=20.0, fade_ms=5.0, damping_n_m_s_per_rad=3.0)
    f = policy.freshness(period_ns=1_000_000)
    f.update(True)
    states, gains, damping = [], [], []
    for _ in range(30):
        states.append(f.update(False))
        gains.append(f.gain)
        damping.append(f.damping_gain)
    # age a (cycles since the newest packet) is states[a - 1]
    assert states[:9] == [HOLDING] * 9 and states[9:19] == [DAMPING] * 10 and set(states[19:]) == {LOST}
    assert damping[:9] == [0.0] * 9 and set(damping[9:]) == {1.0}  # damping from 10 ms on, kept in the stop
    assert gains[:9] == [1.0] * 9 and gains[9:14] == pytest.approx([0.8, 0.6, 0.4, 0.2, 0.0]) and set(gains[14:]) == {0.0}
    assert f.update(True) == OK and f.gain == 1.0 and f.damping_gain == 0.0
    assert f.lost_events == 1


def test_a_stop_comes_at_the_latest_at_stop_after_even_while_the_force_still_fades():
    f = LossPolicy(damping_after_ms=15.0, stop_after_ms=20.0, fade_ms=50.0).freshness(1_000_000)
    f.update(True)
    for _ in range(19):
        f.update(False)
    assert f.state == DAMPING and 0.0 < f.gain < 1.0
    f.update(False)
    assert f.state == LOST and f.gain == 0.0


@pytest.mark.parametrize("kwargs, key", [({"damping_after_ms": 30.0}, "damping_after_ms"),
                                         ({"stop_after_ms": 0.0}, "stop_after_ms"),
                                         ({"damping_n_m_s_per_rad": -1.0}, "damping_n_m_s_per_rad")])
def test_loss_policy_refuses_bad_settings_naming_the_key(kwargs, key):
    with pytest.raises((ConfigError, ValueError), match=key):
        LossPolicy(**kwargs)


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
