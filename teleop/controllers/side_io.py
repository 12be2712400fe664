"""What a side's core takes and gives each cycle (DESIGN.md section 2): the hardware's state and the wrapper's
requests in, the hardware command, the message to the peer, the telemetry record and the node state out.

The same three types serve both sides and both wrappers (the real-time node, the lockstep runner).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.controllers.messages import CommandMessage, FeedbackMessage
from teleop.controllers.node_state import NodeState


@dataclass(slots=True)
class SideSensing:
    """What the hardware gave this cycle (a node: from RobotHardware.read)."""

    t_ns: int  # when the hardware was read [ns], the core's only time base
    q_rad: np.ndarray  # (n,) measured joint positions
    wrench_sensor: np.ndarray  # (6,) JR3 frame, tool gravity removed [N, N m]
    powered: bool  # every amplifier reports enabled
    fault: str = ""  # "" or the hardware's one-line fault reason (device, cause)
    # when the devices sampled q_rad [ns] (t_ns's clock; None: at t_ns). A node's read that brought no new angles
    # keeps the time of the last ones, so the velocity is differenced over the angles' own interval: a reading
    # that came a cycle late neither zeroes the velocity in that cycle nor doubles it in the next
    sample_t_ns: int | None = None


@dataclass(slots=True)
class CoreRequests:
    """What the wrapper asks this cycle (each flag for the cycle it is set in)."""

    engage: bool = False  # master: the operator's engage (pedal; the scenario in simulation)
    reset: bool = False  # leave FAULT for READY
    stop: bool = False  # SIGTERM/SIGINT: go to STOPPING
    fault: str = ""  # a fault the wrapper found (overrun run, HAL exception) -> FAULT
    psi_rad: float | None = None  # master: the operator's own swivel angle (elbow tracker), else None
    quat_head: np.ndarray | None = None  # master: the operator's head orientation (HMD tracker), else None
    head_sample_ns: int | None = None  # master: the tracker's own time stamp of quat_head [ns], else None
    psi_held: bool = False  # master: psi_rad is the one sent before, held (the operator near a swivel singularity)
    round_trip_ns: int = 0  # master: the link's newest round trip (0: none measured yet): the force filter's cutoff
    periods: int = 1  # control periods since the last step: 1, more after missed deadlines (the loop's grid)


@dataclass(slots=True)
class CoreOutput:
    """One cycle's result. Arrays are fresh each cycle except `record`, which the core overwrites next cycle."""

    state: NodeState
    tau_nm: np.ndarray  # (n,) joint torques for RobotHardware.write
    power: bool  # amplifiers wanted on (False: the wrapper disables them)
    message: CommandMessage | FeedbackMessage  # to the peer this cycle
    link_code: int  # this side's link freshness code (the packets' state byte)
    status: int  # slave: STATUS_* bits of the feedback; master: 0
    record: np.ndarray  # this cycle's telemetry record (a structured scalar of core.schema; the wrapper fills
    # the loop, link and hal fields)
    event: str  # "" or one log line of this cycle's state change, with the reason
