"""The master<->slave messages as the two cores exchange them: the decoded payloads of the link's packets
(teleop/link/packets.py encodes and decodes exactly these, as its Command and Feedback).

Named tuples, not frozen dataclasses: one is made every cycle, and a named tuple costs a tenth to build. Arrays of
a decoded message are read-only views of the packet's bytes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# the feedback's status bits (FeedbackMessage.status)
STATUS_ENGAGED = 0x1  # the slave's clutch couples it to the master
STATUS_IK_CONVERGED = 0x2  # configuration control met its tolerance this cycle
STATUS_CLIPPED = 0x4  # a reference, torque or current was clipped this cycle
STATUS_FAULT = 0x8  # the slave is in FAULT (or STOPPING): it holds its safe state and follows no command


class CommandMessage(NamedTuple):
    """Master -> slave, every cycle: what SlavePipeline.step reads, plus the master's twist, head and energy."""

    p_master_m: np.ndarray  # (3,) handle reference position, master base frame
    quat_master: np.ndarray  # (4,) handle reference orientation [w, x, y, z]
    psi_rad: float | None  # elbow swivel command, or None: the slave keeps its own
    engage: bool  # the operator's clutch (the slave re-anchors at each rising edge)
    twist_master: np.ndarray  # (6,) [v m/s, w rad/s], master base frame
    quat_head: np.ndarray | None  # (4,) the operator's head orientation [w, x, y, z], master base; None: not tracked
    energy_in_j: np.ndarray  # (6,) the master's cumulative input energy per axis [J] (passivity observer)


class FeedbackMessage(NamedTuple):
    """Slave -> master, every cycle."""

    wrench_n: np.ndarray  # (6,) h_r [N, N m], the tool on its environment, master base frame
    p_tool_m: np.ndarray  # (3,) measured tool position, slave base frame
    quat_tool: np.ndarray  # (4,)
    p_compliant_m: np.ndarray  # (3,) compliant tool position, slave base frame
    quat_compliant: np.ndarray  # (4,)
    status: int  # STATUS_* bits
    energy_in_j: np.ndarray  # (6,) the slave's cumulative input energy per axis [J] (passivity observer)
