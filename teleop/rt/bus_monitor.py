"""Listening to one side's CAN buses: every frame decoded (can_decode), the devices' last NMT and CiA 402
states, the EMCY history, per-bus frame counts and error counters; optionally a capture file.

BusMonitor only listens: it opens the configured buses (can_setup.open_bus) and sends nothing. drain() reads
every bus without waiting, in the caller's thread (no thread, no notifier), so a test can call it between the
cycles of a simulated host and the CLI between short sleeps.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import can

from teleop.drivers import can_setup
from teleop.drivers.can_decode import HOST, BusDecoder, Decoded
from teleop.drivers.hardware_config import HardwareConfig
from teleop.errors import ConfigError

LOG_SUFFIXES = (".asc", ".blf", ".csv", ".log")
"""Capture formats python-can's Logger writes and SavvyCAN reads (chosen by the file's extension)."""
FAULT_STATES = ("FAULT", "FAULT_REACTION_ACTIVE")
FROM_DEVICE = frozenset(("TPDO1", "EMCY", "heartbeat", "SDO response", "JR3 forces", "JR3 moments", "JR3 ACK",
                         "JR3 bootup"))


@dataclass
class Frame:
    """One received frame: when (the interface's timestamp [s]), on which bus, its id and what it means."""

    timestamp_s: float
    bus: str
    can_id: int
    data: bytes
    decoded: Decoded


class BusMonitor:
    """The configured buses of `hw`, listened to; `log_path` (.asc, .blf, .csv, .log) records every frame."""

    def __init__(self, hw: HardwareConfig, log_path: Path | None = None):
        if hw.transport != "can":
            raise ConfigError(f"transport {hw.transport!r}: `diag bus` listens to CAN buses; this hardware file "
                              "has none (use a config/hardware/*_can.toml file)")
        if log_path is not None and Path(log_path).suffix.lower() not in LOG_SUFFIXES:
            raise ConfigError(f"--log {log_path}: extension {Path(log_path).suffix!r} not allowed; allowed "
                              f"{', '.join(LOG_SUFFIXES)}")
        self.hw = hw
        self._decoders = {b.name: BusDecoder(hw, b.name) for b in hw.buses}
        self.frame_counts: Counter[str] = Counter()
        self.errors = {b.name: {"error_frames": 0, "undecoded_frames": 0, "state": None} for b in hw.buses}
        self.emcy: list[dict] = []
        self.nmt_state: dict[str, str] = {}
        self.cia402_state: dict[str, str] = {}
        self.heard: set[str] = set()
        self.buses: dict[str, can.BusABC] = {}
        self._logger = None
        try:
            for b in hw.buses:
                self.buses[b.name] = can_setup.open_bus(b)
            if log_path is not None:
                self._logger = can.Logger(str(log_path))
        except Exception:
            self.close()
            raise

    def drain(self) -> list[Frame]:
        """Every frame pending on every bus, decoded and accounted; never waits."""
        out = []
        for name, bus in self.buses.items():
            msg = bus.recv(timeout=0)
            while msg is not None:
                out.append(self._account(name, msg))
                msg = bus.recv(timeout=0)
            if type(bus).state is not can.BusABC.state:  # the interface reports its controller's state
                self.errors[name]["state"] = bus.state.name
        return out

    def _account(self, bus_name: str, msg: can.Message) -> Frame:
        if self._logger is not None:
            msg.channel = bus_name  # a capture of several buses names each frame's bus
            self._logger(msg)
        data = bytes(msg.data)
        if msg.is_error_frame:
            self.errors[bus_name]["error_frames"] += 1
            decoded = Decoded("error frame", None, {"error_class": msg.arbitration_id, "data": data.hex()})
        elif msg.is_extended_id or msg.is_remote_frame or msg.is_fd:
            decoded = Decoded("unknown", None, {"data": data.hex(), "why": "not a classic 11-bit data frame"})
        else:
            decoded = self._decoders[bus_name].decode(msg.arbitration_id, data)
        if decoded.name == "unknown" or "error" in decoded.fields:
            self.errors[bus_name]["undecoded_frames"] += 1
        self.frame_counts[decoded.name] += 1
        self._track(bus_name, msg.timestamp, decoded)
        return Frame(msg.timestamp, bus_name, msg.arbitration_id, data, decoded)

    def _track(self, bus_name: str, timestamp_s: float, d: Decoded) -> None:
        # frames the host sends to a device (RPDO1, SDO requests, JR3 commands) say nothing about the device
        if d.device is None or d.device == HOST or d.name not in FROM_DEVICE or "error" in d.fields:
            return
        self.heard.add(d.device)
        if d.name == "heartbeat":
            self.nmt_state[d.device] = d.fields["nmt_state"]
        elif d.name == "TPDO1":
            self.cia402_state[d.device] = d.fields["cia402_state"]
        elif d.name == "EMCY":
            self.emcy.append({"timestamp_s": timestamp_s, "bus": bus_name, "device": d.device} | d.fields)

    def devices(self) -> list[dict]:
        """Every configured device: heard or not, its last NMT state (heartbeat) and CiA 402 state (TPDO1)."""
        return [{"name": d.name, "role": d.role, "bus": d.bus, "node_id": d.node_id, "heard": d.name in self.heard,
                 "nmt_state": self.nmt_state.get(d.name), "cia402_state": self.cia402_state.get(d.name)}
                for d in self.hw.devices]

    def problems(self) -> list[str]:
        """What is wrong, one line each: devices never heard, drives in fault, drives whose last EMCY is an
        error not yet reset. Empty: all well."""
        out = []
        last_emcy = {e["device"]: e for e in self.emcy}
        for d in self.devices():
            if not d["heard"]:
                out.append(f"{d['name']} (bus {d['bus']}, node {d['node_id']}): not heard")
            elif d["cia402_state"] in FAULT_STATES:
                out.append(f"{d['name']}: CiA 402 state {d['cia402_state']}")
            elif d["name"] in last_emcy and last_emcy[d["name"]]["error_code"] != 0:
                e = last_emcy[d["name"]]
                out.append(f"{d['name']}: EMCY 0x{e['error_code']:04x} {e['description']}")
        return out

    def summary(self) -> dict:
        return {"buses": [{"name": b.name, "interface": b.interface, "channel": b.channel} for b in self.hw.buses],
                "devices": self.devices(), "emcy": self.emcy, "frames": dict(sorted(self.frame_counts.items())),
                "errors": self.errors, "problems": self.problems()}

    def close(self) -> None:
        """Shut the buses down and finish the capture file; idempotent."""
        buses, self.buses = self.buses, {}
        for b in buses.values():
            b.shutdown()
        logger, self._logger = self._logger, None
        if logger is not None:
            logger.stop()
