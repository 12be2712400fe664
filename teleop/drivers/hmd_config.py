"""The HMD tracker of the master side (`[hardware.hmd]`): where its head-pose datagrams come from, how old a
pose may be. The datagram: teleop/drivers/hmd_codec.py."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass

from teleop.schema import spec


@dataclass(frozen=True, kw_only=True)
class HmdConfig:
    """The HMD tracker: a UDP stream of head poses (hmd_codec) at the tracker's own rate."""

    tracker_host: str = spec(doc="the tracker's IP address: datagrams from any other address are dropped")
    local_host: str = spec("127.0.0.1", doc="the host's address the tracker sends to (bind address)")
    local_port: int = spec(47300, ge=0, le=65535, doc="the host's UDP port the tracker sends to (0: any free port)")
    rate_hz: float = spec(90.0, gt=0, le=2000, doc="the tracker's nominal pose rate [Hz] (the simulator's rate; "
                                                   "the driver takes what comes)")
    timeout_ms: int = spec(100, ge=1, le=10_000, doc="a head pose older than this is no longer sent to the slave, "
                                                     "whose camera head then comes to rest [ms]")

    def __post_init__(self):
        for key in ("tracker_host", "local_host"):
            try:
                ipaddress.ip_address(getattr(self, key))
            except ValueError:
                raise ValueError(f"{key} = {getattr(self, key)!r}: expected an IP address (e.g. 127.0.0.1)") from None
        if self.timeout_ms * 1e-3 * self.rate_hz < 2.0:
            raise ValueError(f"timeout_ms = {self.timeout_ms}: allowed >= {2000.0 / self.rate_hz:.0f} (two poses "
                             f"at rate_hz = {self.rate_hz:g})")
