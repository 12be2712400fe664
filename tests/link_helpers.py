"""Packets for the link tests: senders of both kinds with random but valid contents."""

from __future__ import annotations

import numpy as np

from teleop.link.auth import Tagger
from teleop.link.packets import TYPE_COMMAND, TYPE_FEEDBACK
from teleop.link.session import LinkSession

KEY = b"0123456789abcdef0123456789abcdef"
OTHER_KEY = b"fedcba9876543210fedcba9876543210"


def unit_quaternion(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def make_pair(key: bytes | None):
    """(master session, slave session) sharing `key` (None: CRC)."""
    return LinkSession(TYPE_COMMAND, TYPE_FEEDBACK, Tagger(key)), LinkSession(TYPE_FEEDBACK, TYPE_COMMAND, Tagger(key))


def random_command(session: LinkSession, rng: np.random.Generator, t_ns: int):
    """(bytes, the values sent) of a random valid command."""
    values = dict(p=rng.normal(size=3), q=unit_quaternion(rng), v=rng.normal(size=3), w=rng.normal(size=3),
                  psi=float(rng.normal()) if rng.random() < 0.5 else None, engage=bool(rng.random() < 0.5),
                  head=unit_quaternion(rng) if rng.random() < 0.5 else None, energy=rng.exponential(size=6),
                  state=int(rng.integers(0, 4)))
    data = bytes(session.encode_command(t_ns, values["state"], values["p"], values["q"], values["v"], values["w"],
                                        values["psi"], values["engage"], values["head"], values["energy"]))
    return data, values


def random_feedback(session: LinkSession, rng: np.random.Generator, t_ns: int):
    values = dict(wrench=rng.normal(size=6) * 10, p=rng.normal(size=3), q=unit_quaternion(rng), pc=rng.normal(size=3),
                  qc=unit_quaternion(rng), status=int(rng.integers(0, 2**32)), energy=rng.exponential(size=6),
                  state=int(rng.integers(0, 4)))
    data = bytes(session.encode_feedback(t_ns, values["state"], values["wrench"], values["p"], values["q"],
                                         values["pc"], values["qc"], values["status"], values["energy"]))
    return data, values
