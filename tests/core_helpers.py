"""Both sides' cores as the tests build them: the shipped configs, a sensing at a pose, a peer message."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from teleop.controllers.master_core import MasterCore
from teleop.controllers.messages import STATUS_ENGAGED, CommandMessage, FeedbackMessage
from teleop.controllers.models import master_model, slave_model
from teleop.controllers.side_io import CoreRequests, SideSensing
from teleop.controllers.slave_core import SlaveCore
from teleop.rt.config import load_master_config, load_slave_config

ROOT = Path(__file__).resolve().parents[1]
PERIOD_NS = 1_000_000
ZERO6 = np.zeros(6)


@lru_cache(maxsize=None)
def configs():
    return load_master_config(ROOT / "config/master.toml"), load_slave_config(ROOT / "config/slave.toml")


def make_core(side: str, **overrides):
    """A new core of `side` at its home pose, not yet configured; overrides replace config sections."""
    from dataclasses import replace

    master, slave = configs()
    if side == "master":
        cfg = replace(master, **overrides)
        return MasterCore(cfg, master_model(cfg))
    cfg = replace(slave, **overrides)
    return SlaveCore(cfg, slave_model(cfg))


def home_q(core) -> np.ndarray:
    pipe = core.pipeline
    return pipe.home_q() if hasattr(pipe, "home_q") else pipe.kinematics.home_q()


def sensing(k: int, q, powered: bool = True, fault: str = "", wrench=ZERO6) -> SideSensing:
    return SideSensing(k * PERIOD_NS, np.array(q, dtype=float), np.array(wrench, dtype=float), powered, fault)


def peer_for(core, engage: bool = True):
    """A valid message of the other side: the master's command at the slave's start pose mapped back, or a
    feedback with no wrench."""
    if core.side == "slave":
        return CommandMessage(np.array((0.1, 0.0, 0.0)), np.array((1.0, 0.0, 0.0, 0.0)), None, engage, np.zeros(6),
                              None, np.zeros(6))
    return FeedbackMessage(np.zeros(6), np.zeros(3), np.array((1.0, 0, 0, 0)), np.zeros(3), np.array((1.0, 0, 0, 0)),
                           STATUS_ENGAGED, np.zeros(6))


def engage_requests(core, engage: bool = True) -> CoreRequests:
    """The wrapper's requests that engage `core` (the master's operator engages; the slave follows its peer)."""
    return CoreRequests(engage=engage if core.side == "master" else False)
