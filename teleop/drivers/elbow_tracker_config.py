"""The elbow tracker's section of a master hardware file: `[hardware.elbow_tracker]` (optional).

Without the table the master has no tracker and sends no psi: the slave keeps the swivel angle it had when
the clutch engaged. With it, the tracker's arm samples (elbow_tracker_codec) arrive on a UDP port of the host.
"""

from __future__ import annotations

from dataclasses import dataclass

from teleop.schema import spec

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class ElbowTrackerConfig:
    """A strap-on tracker of the operator's shoulder, elbow and wrist streaming UDP datagrams to the host."""

    tracker_host: str = spec(doc="the tracker's IP address: datagrams from any other address are dropped")
    local_port: int = spec(ge=0, le=65535, doc="the host's UDP port the tracker sends to (0: any free port)")
    local_address: str = spec("", doc="the host address to listen on (empty: the loopback address when the "
                                      "tracker is on loopback, else every address)")
    timeout_ms: int = spec(50, ge=1, le=10_000, doc="no complete sample for this long: the tracker is lost, the "
                                                    "master sends no psi and the slave holds the psi it was sent "
                                                    "last [ms]")
    rotation_master_tracker: Vec3 = spec((0.0, 0.0, 0.0), ge=-7.0, le=7.0,
                                         doc="rotation vector [rad] of the tracker's frame in the master's base "
                                             "frame (psi needs only directions, so no translation)")
