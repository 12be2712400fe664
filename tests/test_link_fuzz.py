"""Fuzz: 100k+ random and mutated datagrams per tag kind at a receiving session. No exception escapes, and
the only packets ever accepted are genuine ones, each once, in increasing seq (so no replay, no forgery and
no corruption can change a command)."""

import random

import numpy as np
import pytest

from link_helpers import KEY, OTHER_KEY, make_pair, random_command
from teleop.link.packets import COMMAND_SIZE

N_DATAGRAMS = 100_000


@pytest.mark.parametrize("key", [None, KEY], ids=["crc32", "hmac"])
def test_no_bad_datagram_is_accepted_and_none_raises(key):
    rng = np.random.default_rng(2024)  # the packets' contents
    r = random.Random(2024)  # the fuzzing choices (Python's generator: a tenth of numpy's cost per scalar)
    master, slave = make_pair(key)
    wrong_master, _ = make_pair(OTHER_KEY if key else KEY)  # a peer with another key (or one where there is none)
    genuine: list[bytes] = []
    accepted: set[bytes] = set()
    last_seq = 0
    kinds = np.zeros(7, dtype=np.int64)
    for i in range(N_DATAGRAMS):
        kind = r.randrange(7)
        kinds[kind] += 1
        if kind == 0 or not genuine:  # a genuine packet
            data, _ = random_command(master, rng, t_ns=i * 1000)
            genuine.append(data)
        elif kind == 1:  # random bytes, any length
            data = r.randbytes(r.randrange(2 * COMMAND_SIZE))
        elif kind == 2:  # bit flips in a genuine packet
            b = bytearray(r.choice(genuine))
            for _ in range(r.randint(1, 8)):
                bit = r.randrange(8 * len(b))
                b[bit >> 3] ^= 1 << (bit & 7)
            data = bytes(b)
        elif kind == 3:  # truncated
            g = r.choice(genuine)
            data = g[:r.randrange(len(g))]
        elif kind == 4:  # extended
            data = r.choice(genuine) + r.randbytes(r.randint(1, 63))
        elif kind == 5:  # a replay of a genuine packet
            data = r.choice(genuine)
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
