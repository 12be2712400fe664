"""Fuzz: 100k+ random and mutated datagrams per tag kind at a receiving session. No exception escapes, and
the only packets ever accepted are genuine ones, each once, in increasing seq (so no replay, no forgery and
no corruption can change a command)."""

import numpy as np
import pytest

from link_helpers import KEY, OTHER_KEY, make_pair, random_command
from teleop.link.packets import COMMAND_SIZE

N_DATAGRAMS = 100_000


@pytest.mark.parametrize("key", [None, KEY], ids=["crc32", "hmac"])
def test_no_bad_datagram_is_accepted_and_none_raises(key):
    rng = np.random.default_rng(2024)
    master, slave = make_pair(key)
    wrong_master, _ = make_pair(OTHER_KEY if key else KEY)  # a peer with another key (or one where there is none)
    genuine: list[bytes] = []
    accepted: set[bytes] = set()
    last_seq = 0
    kinds = np.zeros(7, dtype=np.int64)
    for i in range(N_DATAGRAMS):
        kind = int(rng.integers(0, 7))
        kinds[kind] += 1
        if kind == 0 or not genuine:  # a genuine packet
            data, _ = random_command(master, rng, t_ns=i * 1000)
            genuine.append(data)
        elif kind == 1:  # random bytes, any length
            data = rng.bytes(int(rng.integers(0, 2 * COMMAND_SIZE)))
        elif kind == 2:  # bit flips in a genuine packet
            b = bytearray(genuine[int(rng.integers(len(genuine)))])
            for bit in rng.integers(0, 8 * len(b), size=int(rng.integers(1, 9))):
                b[bit >> 3] ^= 1 << (bit & 7)
            data = bytes(b)
        elif kind == 3:  # truncated
            g = genuine[int(rng.integers(len(genuine)))]
            data = g[:int(rng.integers(0, len(g)))]
        elif kind == 4:  # extended
            data = genuine[int(rng.integers(len(genuine)))] + rng.bytes(int(rng.integers(1, 64)))
        elif kind == 5:  # a replay of a genuine packet
            data = genuine[int(rng.integers(len(genuine)))]
        else:  # made with the wrong key (or with none)
            data, _ = random_command(wrong_master, rng, t_ns=i * 1000)
        packet = slave.receive(data, t_ns=i * 1000 + 1)
        if packet is not None:
            assert data not in accepted, "a packet was accepted twice (replay)"
            assert data in genuine[-1:], "only the newest genuine packet may be accepted"
            assert packet.header.seq > last_seq
            accepted.add(data)
            last_seq = packet.header.seq
    s = slave.stats
    assert kinds.min() > N_DATAGRAMS // 10  # every kind was exercised
    assert s.accepted == len(accepted) == len(genuine)  # every genuine packet arrived newest, and only they
    assert sum(s.rejected.values()) + s.duplicate + s.reordered == N_DATAGRAMS - len(genuine)
    assert s.rejected["tag"] > 0 and s.rejected["short"] > 0 and s.rejected["oversized"] > 0
