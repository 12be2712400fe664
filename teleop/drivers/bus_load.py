"""Load of each CAN bus of a side: the frames its devices put on it every second, in bits, over the bit rate.

A classic CAN data frame with an 11-bit id and d data bytes is 47 + 8 d bits with the 3-bit interframe space
(SOF 1, id 11, RTR 1, IDE 1, r0 1, DLC 4, data 8d, CRC 15, CRC delimiter 1, ACK 2, EOF 7, IFS 3): the best
case, with no stuff bits. The transmitter inserts a stuff bit after five equal bits in the 34 + 8 d bits from
SOF to the end of the CRC; the worst case is one after the first five and then one every four, floor((34 + 8 d
- 1) / 4) bits more. So an 8-byte frame is 111-135 bits (DESIGN.md §4).

Per cycle (period_ns) each bus carries one SYNC (0 bytes); each drive an RPDO1 (4 bytes: controlword,
target torque) and a TPDO1 (6 bytes: statusword, position); the JR3 bridge a FORCES and a MOMENTS frame
(8 bytes each). Slower: each drive's heartbeat (1 byte every heartbeat_ms) and the host's heartbeat on every
bus (1 byte every host_heartbeat_ms). Event frames (EMCY, SDO, NMT) are not periodic and not counted: they are
what the margin to 100 % is for.
"""

from __future__ import annotations

from dataclasses import dataclass

from teleop.errors import ConfigError

RPDO1_BYTES = 4
TPDO1_BYTES = 6
JR3_FRAME_BYTES = 8
SYNC_BYTES = 0
HEARTBEAT_BYTES = 1


def frame_bits_best(data_bytes: int) -> int:
    """Bits on the wire of a classic 11-bit-id data frame with no stuff bits, interframe space included."""
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"data_bytes = {data_bytes}: allowed 0..8 (classic CAN)")
    return 47 + 8 * data_bytes


def frame_bits_worst(data_bytes: int) -> int:
    """Bits on the wire of the same frame with the most stuff bits its content can cause."""
    return frame_bits_best(data_bytes) + (34 + 8 * data_bytes - 1) // 4


@dataclass(frozen=True)
class BusLoad:
    """One bus's periodic traffic: frames per second and the share of the bit rate they use (0..1)."""

    name: str
    bitrate: int
    frames_per_s: float
    load_best: float
    load_worst: float
    devices: tuple[str, ...]

    def as_dict(self) -> dict:
        return {"name": self.name, "bitrate": self.bitrate, "frames_per_s": self.frames_per_s,
                "load_best": self.load_best, "load_worst": self.load_worst, "devices": list(self.devices)}


class _Tally:
    def __init__(self):
        self.frames_per_s = 0.0
        self.bits_best = 0.0
        self.bits_worst = 0.0

    def add(self, data_bytes: int, per_s: float):
        self.frames_per_s += per_s
        self.bits_best += per_s * frame_bits_best(data_bytes)
        self.bits_worst += per_s * frame_bits_worst(data_bytes)


def bus_loads(cfg) -> list[BusLoad]:
    """Every bus's load for a HardwareConfig (or anything with its period_ns, host_heartbeat_ms, buses and
    devices); empty for a side on the I/O board."""
    cycles_per_s = 1e9 / cfg.period_ns
    out = []
    for bus in cfg.buses:
        t = _Tally()
        t.add(SYNC_BYTES, cycles_per_s)
        t.add(HEARTBEAT_BYTES, 1000.0 / cfg.host_heartbeat_ms)
        names = []
        for d in cfg.devices:
            if d.bus != bus.name:
                continue
            names.append(d.name)
            if d.role == "drive":
                t.add(RPDO1_BYTES, cycles_per_s)
                t.add(TPDO1_BYTES, cycles_per_s)
                t.add(HEARTBEAT_BYTES, 1000.0 / d.heartbeat_ms)
            else:
                t.add(JR3_FRAME_BYTES, 2 * cycles_per_s)
        out.append(BusLoad(bus.name, bus.bitrate, t.frames_per_s, t.bits_best / bus.bitrate,
                           t.bits_worst / bus.bitrate, tuple(names)))
    return out


def check_bus_loads(cfg, where: str, max_load: float | None = None) -> list[BusLoad]:
    """bus_loads(cfg), or ConfigError when a bus exceeds max_load (default MAX_BUS_LOAD) worst case: the
    message lists every bus's worst-case load."""
    from teleop.drivers.hardware_config import MAX_BUS_LOAD

    limit = MAX_BUS_LOAD if max_load is None else max_load
    loads = bus_loads(cfg)
    over = [b for b in loads if b.load_worst > limit]
    if over:
        listing = ", ".join(f"{b.name} {100 * b.load_worst:.1f} % ({len(b.devices)} devices)" for b in loads)
        raise ConfigError(
            f"{where}: hardware.buses: bus {over[0].name!r} would carry {100 * over[0].load_worst:.1f} % worst case, "
            f"allowed <= {100 * limit:.0f} %; worst-case load of every bus: {listing}. Move devices to another bus "
            "or lengthen period_ns")
    return loads
