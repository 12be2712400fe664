"""The CAN Transport: CiA 402 drives and the JR3 CAN bridge on the configured buses, no thread.

configure() opens every bus (bus_factory, default can_setup.open_bus) and sets every device up (SDO, NMT, JR3
commands; idle() is called while waiting for answers). The cycle:

- read(t_ns, period_ns): drain every bus without waiting (can_frames.pending_frames) and route each frame by its id through one dict
  lookup (TPDO1, EMCY, heartbeat of each drive; FORCES, MOMENTS, BOOTUP of the JR3). Dropped and counted in
  RawSample.counters, never raised: unknown ids (`unknown_id`), wrong lengths (`bad_length`), remote
  frames (`remote_frame`), JR3 halves without partner (`jr3_unpaired`) or not newer (`jr3_stale`). Error
  frames (SocketCAN's error class in the id) count `error_frames`; error-passive and bus-off, from error
  frames or from the controller state an interface reports (python-can's `bus.state`, read once per cycle
  where the interface implements it), are faults of the bus (`bus_error_passive`, `bus_off`), as is a send
  the bus refuses (`tx_errors`). Heartbeat consumer
  supervision of each drive.
- write(t_ns, period_ns, enable, current_a): per drive one controlword step and the target torque [per mille
  of 0x6076] from the current; RPDOs, then SYNC, on each bus, as one burst per bus of a fixed layout
  (can_frames.layout_sender); the host heartbeat every host_heartbeat_ms.

Amplifier bits from each drive's statusword, heartbeat and last EMCY (cia402_drive.Cia402Drive.amp_bits).
"""

from __future__ import annotations

from collections.abc import Callable

import can
import numpy as np

from teleop.drivers import can_setup
from teleop.drivers import cia402_codec as co
from teleop.drivers.can_frames import FLAG_ERROR, FLAG_REMOTE, layout_sender, pending_frames
from teleop.drivers.cia402_drive import Cia402Drive
from teleop.drivers.hardware_config import BusConfig, HardwareConfig
from teleop.drivers.jr3_can_bridge import Jr3CanBridge
from teleop.drivers.transport import DeviceFault, RawSample
from teleop.errors import HardwareError

# SocketCAN error frame classes (linux/can/error.h): id bits, and data[1] controller status bits
CAN_ERR_CRTL = 0x004
CAN_ERR_BUSOFF = 0x040
CAN_ERR_CRTL_RX_PASSIVE = 0x10
CAN_ERR_CRTL_TX_PASSIVE = 0x20

_SYNC_FRAME = (co.COB_SYNC, b"")
_HOST_HEARTBEAT_FRAME = (co.COB_HEARTBEAT + co.HOST_NODE_ID, co.HEARTBEAT.pack(co.HB_OPERATIONAL))


class CanTransport:
    """Transport (drivers/transport.py) of a `transport = "can"` hardware config."""

    def __init__(self, cfg: HardwareConfig, bus_factory: Callable[[BusConfig], can.BusABC] | None = None,
                 idle: Callable[[], None] | None = None):
        if cfg.transport != "can":
            raise HardwareError(f"CanTransport needs transport = 'can', the config has {cfg.transport!r}")
        self.cfg = cfg
        self._bus_factory = bus_factory or can_setup.open_bus
        self._idle = idle or can_setup.sleep_briefly
        joints = {j.name: j for j in cfg.joints}
        self.drives = [Cia402Drive(d.name, d.node_id, d.rated_torque_nm, joints[d.joint].torque_constant_nm_per_a,
                                   d.heartbeat_ms) for d in cfg.drives()]
        self._drive_bus = [d.bus for d in cfg.drives()]
        jr3 = cfg.jr3_device()
        self.jr3 = Jr3CanBridge(jr3.name, jr3.node_id, cfg.jr3.filter_cutoff_hz) if jr3 is not None else None
        self._jr3_bus = jr3.bus if jr3 is not None else None
        self.buses: dict[str, can.BusABC] = {}
        self._enable = False
        self._sample = RawSample.empty(len(self.drives))
        self._fresh_now = [False] * len(self.drives)  # the sample's joints_fresh and amp_status, as lists
        self._amp_bits_now = [0] * len(self.drives)
        self._counters = {k: 0 for k in ("unknown_id", "bad_length", "remote_frame", "error_frames",
                                         "bus_error_passive", "bus_off", "tx_errors", "rx_errors", "jr3_unpaired",
                                         "jr3_stale", "tx_frames", "rx_frames")}
        self._bus_faulted: set[str] = set()
        self._next_host_heartbeat_ns: int | None = None
        self._pending_frames: dict[str, Callable] = {}
        self._state_buses: dict[str, can.BusABC] = {}  # buses whose interface reports error-passive / bus-off
        self._last_state: dict[str, can.BusState] = {}
        self._routes: dict[str, dict[int, tuple[Callable, int]]] = {}
        # per open bus (name, routes, drain) and (name, its drives (index, drive), the burst's sender without and
        # with the host heartbeat): what the cycle's loops take
        self._drains: list[tuple[str, dict, Callable]] = []
        self._bursts: list[tuple[str, list[tuple[int, Cia402Drive]], Callable, Callable]] = []
        self._sync_t_ns = 0  # host time of the last SYNC sent
        self._now = [0]  # the time of the read in progress, for the heartbeat handlers
        # no drive's heartbeat can be overdue until this time (the earliest of the drives' last heartbeat +
        # consumer time): the drives' supervise() runs only in the reads after it (None: in the next read)
        self._heartbeats_due_ns: int | None = None
        self._pending: list[DeviceFault] = []  # faults seen in write(), reported by the next read()
        # (drive index, RPDO1 id) of the drives on each bus, in the order of their frames in the bus's burst
        self._rpdos_on: dict[str, list[tuple[int, int]]] = {
            b.name: [(i, self.drives[i].rpdo_id) for i, d in enumerate(self._drive_bus) if d == b.name]
            for b in cfg.buses}

    @property
    def n_joints(self) -> int:
        return len(self.drives)

    @property
    def jr3_full_scales(self) -> np.ndarray:
        return self.jr3.full_scales.copy() if self.jr3 is not None else np.zeros(6, dtype=np.int64)

    @property
    def identities(self) -> dict[str, dict[str, str | None]]:
        """Each drive's device name (0x1008) and software version (0x100A) as read at configure() (None where
        the drive has not the object, or before configure)."""
        return {d.name: {"device_name": d.device_name, "software_version": d.software_version} for d in self.drives}

    # --- lifecycle (not real-time) ------------------------------------------------------------------------

    def configure(self) -> None:
        try:
            for b in self.cfg.buses:
                self.buses[b.name] = self._bus_factory(b)
            for drive, bus in zip(self.drives, self._drive_bus):
                drive.setup(self.buses[bus], self.cfg.host_heartbeat_timeout_ms, self._idle)
            if self.jr3 is not None:
                self.jr3.setup(self.buses[self._jr3_bus], self._idle)
        except Exception:
            self.close()
            raise
        self._build_routes()

    def _build_routes(self) -> None:
        """id -> (handler, payload length) per bus: one dict lookup per received frame; frames read and
        written as tuples (can_frames.py: without can.Message objects where the bus allows)."""
        for name, bus in self.buses.items():
            self._routes[name] = {}
            if type(bus).state is not can.BusABC.state:  # the interface reports its controller's state
                self._state_buses[name] = bus
            self._pending_frames[name] = pending_frames(bus)
        for i, (drive, bus) in enumerate(zip(self.drives, self._drive_bus)):
            r = self._routes[bus]
            r[drive.tpdo_id] = (self._tpdo(i), co.TPDO1.size)
            r[drive.emcy_id] = (drive.on_emcy, co.EMCY.size)
            r[drive.heartbeat_id] = (self._heartbeat(i), co.HEARTBEAT.size)
        if self.jr3 is not None:
            r = self._routes[self._jr3_bus]
            r[self.jr3.forces_id] = (self.jr3.on_forces, 8)
            r[self.jr3.moments_id] = (self.jr3.on_moments, 8)
            r[self.jr3.bootup_id] = (lambda data: self.jr3.on_bootup(), 0)
            r[self.jr3.ack_id] = (lambda data: None, None)  # a late answer to a set-up command
        for r in self._routes.values():  # other nodes' traffic on a shared bus, and our own SYNC seen back
            r.setdefault(co.COB_SYNC, (lambda data: None, None))
        self._drains = [(name, self._routes[name], self._pending_frames[name]) for name in self.buses]
        self._bursts = []
        for name, bus in self.buses.items():
            slots = [(rpdo_id, co.RPDO1.size) for _, rpdo_id in self._rpdos_on[name]]
            self._bursts.append((name, [(i, self.drives[i]) for i, _ in self._rpdos_on[name]],
                                 layout_sender(bus, slots, [_SYNC_FRAME]),
                                 layout_sender(bus, slots, [_SYNC_FRAME, _HOST_HEARTBEAT_FRAME])))

    def _tpdo(self, i: int):
        return self.drives[i].on_tpdo

    def _heartbeat(self, i: int):
        drive = self.drives[i]
        t = self._now

        def handle(data: bytes) -> None:
            drive.on_heartbeat(data, t[0])
            due = self._heartbeats_due_ns
            if due is not None and t[0] + drive.consumer_ns < due:  # only if time went back
                self._heartbeats_due_ns = t[0] + drive.consumer_ns
        return handle

    def activate(self) -> None:
        """Request power: drives in FAULT get one fault reset, then step up one state per write()."""
        self._enable = True
        for d in self.drives:
            d.fault_reset = True

    def deactivate(self) -> None:
        self._enable = False

    def zero_jr3(self) -> None:
        if self.jr3 is None:
            raise HardwareError("zero_jr3: no JR3 is configured")
        self.jr3.zero(self.buses[self._jr3_bus], self._idle)

    def close(self) -> None:
        """Drives to PRE-OPERATIONAL (their PDOs stop, amplifiers off), then the buses shut down. Idempotent."""
        buses, self.buses = self.buses, {}
        self._drains, self._bursts = [], []
        for drive, bus_name in zip(self.drives, self._drive_bus):
            bus = buses.get(bus_name)
            if bus is not None:
                try:
                    bus.send(can.Message(arbitration_id=co.COB_NMT, data=co.NMT.pack(co.NMT_PRE_OPERATIONAL,
                                                                                     drive.node),
                                         is_extended_id=False))
                except Exception:  # closing must finish: a dead bus is closed all the same
                    pass
        for bus in buses.values():
            bus.shutdown()

    # --- cycle ---------------------------------------------------------------------------------------

    def read(self, t_ns: int, period_ns: int) -> RawSample:
        s = self._sample
        faults, self._pending = self._pending, []
        s.faults = faults
        self._now[0] = t_ns
        counters = self._counters
        received = 0  # the devices' `fresh` flags are False here: each read clears them as it takes them
        for name, routes, pending in self._drains:
            try:
                for cid, flags, data in pending():
                    received += 1
                    if flags:
                        if flags & FLAG_ERROR:
                            self._error_frame(name, cid, data, faults)
                        elif flags & FLAG_REMOTE:
                            counters["remote_frame"] += 1
                        else:  # extended id or CAN FD: nothing of ours
                            counters["unknown_id"] += 1
                        continue
                    route = routes.get(cid)
                    if route is None:
                        counters["unknown_id"] += 1
                        continue
                    handler, size = route
                    if size is not None and len(data) != size:
                        counters["bad_length"] += 1
                        continue
                    handler(data)
            except can.CanError as exc:
                counters["rx_errors"] += 1
                self._bus_fault(name, f"receive failed: {exc}", faults)
        counters["rx_frames"] += received
        for name, bus in self._state_buses.items():
            self._bus_state(name, bus.state, faults)
        due = self._heartbeats_due_ns
        if due is None or t_ns > due:
            self._supervise(t_ns)
        # the sample's arrays are this transport's own: a joint's fresh flag and status bits are written only when
        # they change (kept as lists beside them), the counts of every fresh joint
        counts, fresh, status = s.counts, s.joints_fresh, s.amp_status
        was_fresh, last_bits = self._fresh_now, self._amp_bits_now
        for i, d in enumerate(self.drives):
            if d.fresh:
                counts[i] = d.position_counts
                d.fresh = False
                if not was_fresh[i]:
                    fresh[i] = was_fresh[i] = True
            elif was_fresh[i]:
                fresh[i] = was_fresh[i] = False
            if d.amp_bits != last_bits[i]:
                status[i] = last_bits[i] = d.amp_bits
            if d.faults:
                faults.extend(DeviceFault(d.name, reason) for reason in d.faults)
                d.faults.clear()
        j = self.jr3
        if j is not None:
            s.jr3_fresh = j.fresh
            if j.fresh:
                j.fresh = False
                s.jr3_counts[:] = j.counts
                s.jr3_frame_counter = j.frame_counter
                s.jr3_error_word = j.error_word
            counters["jr3_unpaired"] = j.unpaired
            counters["jr3_stale"] = j.stale
            if j.faults:
                faults.extend(DeviceFault(j.name, reason) for reason in j.faults)
                j.faults.clear()
        # the newest TPDO answers the newest SYNC sent (the TPDO carries no SYNC counter): its host time
        s.sample_t_ns = self._sync_t_ns
        s.counters = counters
        return s

    def _supervise(self, t_ns: int) -> None:
        """Each drive's heartbeat consumer check, then the time until which none can find a heartbeat overdue:
        a heartbeat only moves its drive's later, and a lost drive's (in the past) keeps the checks going."""
        for d in self.drives:
            d.supervise(t_ns)
        self._heartbeats_due_ns = min((d.last_heartbeat_ns + d.consumer_ns for d in self.drives), default=None)

    def _error_frame(self, bus: str, error_class: int, data: bytes, faults: list[DeviceFault]) -> None:
        c = self._counters
        c["error_frames"] += 1
        if error_class & CAN_ERR_BUSOFF:
            c["bus_off"] += 1
            self._bus_fault(bus, "bus off (error frame)", faults)
        elif (error_class & CAN_ERR_CRTL and len(data) > 1
              and data[1] & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)):
            c["bus_error_passive"] += 1
            self._bus_fault(bus, "error passive (error frame)", faults)

    def _bus_state(self, bus: str, state: can.BusState, faults: list[DeviceFault]) -> None:
        """The controller state an interface reports (python-can's BusState): entering PASSIVE counts
        bus_error_passive, entering ERROR (bus off) bus_off; both are faults of the bus."""
        if state == self._last_state.get(bus, can.BusState.ACTIVE):
            return
        self._last_state[bus] = state
        if state == can.BusState.PASSIVE:
            self._counters["bus_error_passive"] += 1
            self._bus_fault(bus, "error passive (controller state)", faults)
        elif state == can.BusState.ERROR:
            self._counters["bus_off"] += 1
            self._bus_fault(bus, "bus off (controller state)", faults)

    def _bus_fault(self, bus: str, reason: str, faults: list[DeviceFault]) -> None:
        if bus not in self._bus_faulted:  # reported once; counted every time
            self._bus_faulted.add(bus)
            faults.append(DeviceFault(f"bus {bus}", reason))

    def write(self, t_ns: int, period_ns: int, enable: bool, current_a: np.ndarray) -> None:
        on = enable and self._enable
        current = current_a.tolist()  # Python floats, as float(current_a[i]) gives them, in one call
        heartbeat = self._next_host_heartbeat_ns is None or t_ns >= self._next_host_heartbeat_ns
        if heartbeat:
            self._next_host_heartbeat_ns = t_ns + self.cfg.host_heartbeat_ms * 1_000_000
        for name, drives, send, send_with_heartbeat in self._bursts:
            payloads = [d.rpdo(on, current[i]) for i, d in drives]  # the bus's RPDOs, then SYNC (+ heartbeat)
            try:
                (send_with_heartbeat if heartbeat else send)(payloads)
            except can.CanError as exc:
                self._counters["tx_errors"] += 1
                self._bus_fault(name, f"send refused: {exc}", self._pending)
        self._sync_t_ns = t_ns
        self._counters["tx_frames"] += len(self.drives) + len(self.buses) * (2 if heartbeat else 1)
