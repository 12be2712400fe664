"""The simulation's in-memory link with network latency, jitter and loss (config/sim.toml [link])."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.sim_hw.memory_link import MemoryLink, latency_cycles


def _run(link: MemoryLink, n: int):
    """Send packet k (its number) in cycle k; return [(cycle, packet)] of what was received."""
    got = []
    for k in range(n + link.max_cycles + 1):
        if k < n:
            link.send(k, k)
        p = link.receive(k)
        if p is not None:
            got.append((k, p))
    return got


@pytest.mark.parametrize("delay_ms, cycles", [(0.0, 1), (10.0, 11), (50.0, 51), (200.0, 201), (0.4, 2)])
def test_latency_adds_whole_cycles_to_the_exchange(delay_ms, cycles):
    link = MemoryLink(1, 0.0, np.random.default_rng(0), delay_ms=delay_ms)
    got = _run(link, 20)
    assert [c - p for c, p in got] == [cycles] * 20
    assert latency_cycles(delay_ms, 1_000_000) == cycles - 1


def test_jitter_reorders_within_its_bounds_and_hands_over_the_newest_arrived():
    link = MemoryLink(1, 0.1, np.random.default_rng(4), delay_ms=5.0, jitter_ms=8.0)
    n = 2000
    arrivals = {}
    shadow = MemoryLink(1, 0.1, np.random.default_rng(4), delay_ms=5.0, jitter_ms=8.0)
    for k in range(n):
        a = shadow.draw(k)
        if a is not None:
            arrivals[k] = a
    got = _run(link, n)
    assert all(6 <= arrivals[p] - p <= 14 and c == arrivals[p] for c, p in got)
    # what is handed over in a cycle is the packet sent last among those arrived then
    for c, p in got:
        assert p == max(k for k, a in arrivals.items() if a == c)
    received = [p for _, p in got]
    assert len(set(received)) == len(received)  # never twice
    assert any(b < a for a, b in zip(received, received[1:]))  # an overtaken packet still arrives, later
    assert link.sent == n and link.lost == n - len(arrivals) and link.delivered == len(arrivals)
    assert 0.07 < link.lost / n < 0.13


def test_a_link_without_jitter_draws_what_it_always_drew():
    # the loss draws are the only draws: a seed gives the same losses with or without a latency
    plain = MemoryLink(2, 0.2, np.random.default_rng(9))
    later = MemoryLink(2, 0.2, np.random.default_rng(9), delay_ms=50.0)
    assert [p for _, p in _run(plain, 500)] == [p for _, p in _run(later, 500)]


@pytest.mark.parametrize("kwargs, match", [({"delay_ms": -1.0}, "delay_ms = -1.0: allowed >= 0"),
                                           ({"jitter_ms": float("nan")}, "jitter_ms = nan: allowed >= 0")])
def test_bad_latency_is_refused_naming_the_key(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MemoryLink(1, 0.0, np.random.default_rng(0), **kwargs)
