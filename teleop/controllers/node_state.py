"""The node state machine of DESIGN.md section 8, shared by both sides' cores.

    INIT --configure--> CONFIGURED --powered--> READY <--engage, fresh link / release, link lost--> ENGAGED
    any of CONFIGURED, READY, ENGAGED --fault--> FAULT --reset (cause gone)--> READY (CONFIGURED if unpowered)
    any but INIT --stop--> STOPPING (final)

Every state but READY and ENGAGED outputs the side's safe state. The integer values are what the telemetry
records.
"""

from __future__ import annotations

import enum


class NodeState(enum.IntEnum):
    INIT = 0  # constructed; the hardware not yet read
    CONFIGURED = 1  # hardware readable, the pipeline anchored at the measured pose; safe state until powered
    READY = 2  # amplifiers on, the pipeline runs, holding (not coupled to the peer)
    ENGAGED = 3  # coupled to the peer through a fresh link
    FAULT = 4  # a fault: the safe state, until a reset
    STOPPING = 5  # asked to stop: the safe state, for good


# the arrows of the diagram above; anything else is refused
TRANSITIONS: frozenset[tuple[NodeState, NodeState]] = frozenset({
    (NodeState.INIT, NodeState.CONFIGURED),
    (NodeState.CONFIGURED, NodeState.READY),
    (NodeState.READY, NodeState.ENGAGED),
    (NodeState.ENGAGED, NodeState.READY),
    (NodeState.CONFIGURED, NodeState.FAULT),
    (NodeState.READY, NodeState.FAULT),
    (NodeState.ENGAGED, NodeState.FAULT),
    (NodeState.FAULT, NodeState.READY),
    (NodeState.FAULT, NodeState.CONFIGURED),
    *((s, NodeState.STOPPING) for s in NodeState if s not in (NodeState.INIT, NodeState.STOPPING)),
})

RUNNING = frozenset({NodeState.READY, NodeState.ENGAGED})  # the pipeline drives the hardware
