"""Host side of the camera head: three CiA 402 drives in cyclic synchronous position mode on the head's own bus.

Lifecycle as the robot's hardware: configure() opens the bus and sets each drive up (Cia402Drive.setup in
CSP: 0x6060 = 8, RPDO1 = controlword + target position 0x607A, TPDO1 = statusword + position actual, both on
SYNC; heartbeat producer and consumer), activate()/deactivate() ask for power, close() releases the bus.

Hot path (real-time safe, never raises on bad wire data, no waiting):
- read(t_ns) drains the bus: TPDO1 -> each axis's position [rad] (counts through counts_per_rad), EMCY and
  heartbeats supervised, frames of the wrong length or of no drive of ours counted; a drive without a new
  position for position_timeout_ms, or faulted, makes `fault` the one-line reason (device, cause), and the
  head is then written disabled until reset(); a non-finite target is never sent (the last one is held,
  counted in bad_targets);
- write(t_ns, target_rad) every cycle_divider-th call sends the three RPDOs (one state-machine step toward
  OPERATION ENABLED while active, the target in counts), then the SYNC that makes the drives apply them and
  answer with their TPDOs, and the host's heartbeat when due. A drive that is not enabled is sent its own
  position actual as target: CSP takes the target at once, so enabling never moves the head.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import can
import numpy as np

from teleop.drivers import can_setup
from teleop.drivers import cia402_codec as co
from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.drivers.can_frames import burst_sender, frame_reader
from teleop.drivers.cia402_codec import State
from teleop.drivers.cia402_drive import Cia402Drive
from teleop.drivers.hardware_config import BusConfig

_SYNC = (co.COB_SYNC, b"")
_HOST_HEARTBEAT = (co.COB_HEARTBEAT + co.HOST_NODE_ID, co.HEARTBEAT.pack(co.HB_OPERATIONAL))


@dataclass(slots=True)
class CameraHeadReading:
    t_ns: int
    q_rad: np.ndarray  # (3,) pan, tilt, roll as last reported (the object's own array)
    fresh: bool  # every drive sent a new position since the last read
    enabled: bool  # every drive in OPERATION ENABLED
    fault: str  # "" or the first fault's one-line reason


class CameraHeadDrives:
    """The camera head of `cfg` at control period period_ns; bus_factory opens its bus (default can_setup)."""

    def __init__(self, cfg: CameraHeadConfig, period_ns: int,
                 bus_factory: Callable[[BusConfig], can.BusABC] | None = None):
        self.cfg = cfg
        self.bus_config = BusConfig(name="camera_head", interface=cfg.interface, channel=cfg.channel,
                                    bitrate=cfg.bitrate)
        self._factory = bus_factory or can_setup.open_bus
        self.drives = [Cia402Drive(name, node, j.torque_limit_nm, j.torque_constant_nm_per_a,
                                   cfg.heartbeat_ms, mode=co.MODE_CYCLIC_SYNC_POSITION)
                       for name, j, node in zip(cfg.drive_names(), cfg.joints, cfg.node_id)]
        self._counts_per_rad = np.array(cfg.counts_per_rad())
        self._timeout_ns = cfg.position_timeout_ms * 1_000_000
        self._period_ns = period_ns
        self.bus: can.BusABC | None = None
        self._q = np.zeros(3)
        self._last_fresh_ns = [0, 0, 0]
        self._supervised = [False, False, False]
        self._cycle = 0
        self._active = False
        self._next_heartbeat_ns: int | None = None
        self.fault = ""
        self._last_target = [0, 0, 0]
        self.counters = {"tpdos": 0, "bad_targets": 0, "bad_length": 0, "unknown_id": 0, "error_frames": 0, "rx_errors": 0,
                         "tx_errors": 0, "head_cycles": 0}
        self._routes: dict[int, tuple[Callable, int | None]] = {}

    # --- set-up (not real-time) -----------------------------------------------------------------------------
    def configure(self, idle=can_setup.sleep_briefly) -> None:
        """Open the bus and set every drive up; HardwareError naming the drive and object that failed."""
        if self.bus is not None:
            return
        self.bus = self._factory(self.bus_config)
        try:
            for d in self.drives:
                d.setup(self.bus, self.cfg.host_heartbeat_timeout_ms, idle)
        except Exception:
            self.close()
            raise
        self._next_frame = frame_reader(self.bus)
        self._send_burst = burst_sender(self.bus)
        for i, d in enumerate(self.drives):
            self._routes[d.tpdo_id] = (self._tpdo_handler(i), co.TPDO1.size)
            self._routes[d.emcy_id] = (d.on_emcy, co.EMCY.size)
            self._routes[d.heartbeat_id] = (self._heartbeat_handler(d), co.HEARTBEAT.size)

    def activate(self) -> None:
        self._active = True

    def deactivate(self) -> None:
        self._active = False

    def reset(self) -> None:
        """Leave a fault: one fault reset per drive, supervision restarted."""
        self.fault = ""
        for d in self.drives:
            d.fault_reset = True
            d.faults.clear()
            d.last_heartbeat_ns = None
        self._supervised = [False, False, False]

    def close(self) -> None:
        """Release the bus (safe twice)."""
        bus, self.bus = self.bus, None
        if bus is not None:
            bus.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _tpdo_handler(self, i: int):
        drive = self.drives[i]

        def handle(data: bytes) -> None:
            drive.on_tpdo(data)
            self.counters["tpdos"] += 1
        return handle

    def _heartbeat_handler(self, drive: Cia402Drive):
        def handle(data: bytes) -> None:
            drive.on_heartbeat(data, self._now_ns)
        return handle

    # --- cycle ----------------------------------------------------------------------------------------------
    def read(self, t_ns: int) -> CameraHeadReading:
        self._now_ns = t_ns
        for d in self.drives:
            d.fresh = False
        if self.bus is not None:
            while True:
                try:
                    frame = self._next_frame()
                except can.CanError:
                    self.counters["rx_errors"] += 1
                    break
                if frame is None:
                    break
                cid, flags, data = frame
                if flags:
                    self.counters["error_frames"] += 1
                    continue
                route = self._routes.get(cid)
                if route is None:
                    self.counters["unknown_id"] += 1
                    continue
                handler, size = route
                if len(data) != size:
                    self.counters["bad_length"] += 1
                    continue
                handler(data)
        fresh_all = True
        for i, d in enumerate(self.drives):
            d.supervise(t_ns)
            if not self._supervised[i]:  # supervision starts with the first read (or the first after reset())
                self._supervised[i] = True
                self._last_fresh_ns[i] = t_ns
            if d.fresh:
                self._q[i] = d.position_counts / self._counts_per_rad[i]
                self._last_fresh_ns[i] = t_ns
            else:
                fresh_all = False
                if t_ns - self._last_fresh_ns[i] > self._timeout_ns and not self.fault:
                    self.fault = (f"{d.name}: no position for more than {self.cfg.position_timeout_ms} ms")
            if d.faults and not self.fault:
                self.fault = f"{d.name}: {d.faults[0]}"
            d.faults.clear()
        enabled = all(d.state == State.OPERATION_ENABLED for d in self.drives)
        return CameraHeadReading(t_ns, self._q, fresh_all, enabled and not self.fault, self.fault)

    def write(self, t_ns: int, target_rad: np.ndarray) -> bool:
        """Send this head cycle's RPDOs and SYNC (every cycle_divider-th call); True when it sent."""
        self._cycle += 1
        if self.bus is None or (self._cycle - 1) % self.cfg.cycle_divider:
            return False
        on = self._active and not self.fault
        burst = []
        for i, d in enumerate(self.drives):
            x = float(target_rad[i]) * self._counts_per_rad[i]
            if not (on and d.state == State.OPERATION_ENABLED):
                target = d.position_counts  # CSP takes the target at once: enabling must find it where it is
            elif x == x and abs(x) < 2.0e9:
                target = int(round(x))
            else:  # a non-finite or absurd target is never sent: the last one is held (counted)
                target = self._last_target[i]
                self.counters["bad_targets"] += 1
            self._last_target[i] = target
            burst.append((d.rpdo_id, d.rpdo_position(on, target)))
        burst.append(_SYNC)
        if self._next_heartbeat_ns is None or t_ns >= self._next_heartbeat_ns:
            self._next_heartbeat_ns = t_ns + self.cfg.host_heartbeat_ms * 1_000_000
            burst.append(_HOST_HEARTBEAT)
        try:
            self._send_burst(burst)
        except can.CanError as exc:
            self.counters["tx_errors"] += 1
            if not self.fault:
                self.fault = f"camera head bus {self.cfg.channel!r}: send refused: {exc}"
        self.counters["head_cycles"] += 1
        return True
