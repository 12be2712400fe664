"""Host side of one CiA 402 drive in cyclic synchronous torque (the arms' joints) or position mode (the camera
head): set-up by SDO/NMT, then the cycle.

Set-up (not real-time, `setup()`): check the device type is a CiA 402 drive; read its device name 0x1008
and software version 0x100A (segmented SDO uploads; None where the drive has not the optional objects), kept
in `device_name` and `software_version` for the logs and diagnostics; mode 0x6060 = 10 (CST); rated
torque 0x6076; RPDO1 = controlword + target torque and TPDO1 = statusword + position actual, both on SYNC
(each PDO disabled while its mapping is written, as CiA 301 requires); heartbeat producer 0x1017; heartbeat
consumer 0x1016 on the host's heartbeat, so a silent host faults the drive by itself; then NMT START.

Cycle (real-time safe, no waiting): `on_frame()` takes TPDO1, EMCY and heartbeat frames; `controlword()`
steps the statusword state machine one step toward the wanted state; `rpdo()` packs controlword and target
torque [per mille of rated torque] from a motor current [A] through the torque constant (CST);
`rpdo_position()` packs controlword and target position [counts] (CSP, mode=MODE_CYCLIC_SYNC_POSITION: set-up
writes 0x6060 = 8 and maps RPDO1 = controlword + target position 0x607A). Heartbeat
supervision: a drive silent for more than `consumer_ns` (2.5 producer periods) or reporting a state other
than OPERATIONAL is a fault. Faults go to `faults` as (reason) strings; the transport names the device.
"""

from __future__ import annotations

import can

from teleop.drivers import can_setup
from teleop.drivers import cia402_codec as co
from teleop.drivers.cia402_codec import State
from teleop.drivers.transport import AMP_ENABLED, AMP_FAULT, AMP_OVER_CURRENT, AMP_WATCHDOG
from teleop.errors import HardwareError

_OPERATION_ENABLED = State.OPERATION_ENABLED
_CW_ENABLE_OPERATION = co.CW_ENABLE_OPERATION
_pack_rpdo1 = co.RPDO1.pack
_unpack_tpdo1 = co.TPDO1.unpack
_STATE_BY_BITS, _STATE_BITS = co.STATE_BY_BITS, co.STATE_BITS


def _amp_input(attr: str, doc: str) -> property:
    """A property kept in `attr` whose setter also recomputes the drive's amplifier bits (Cia402Drive.amp_bits):
    each input changes only on an event, and the cycle reads the bits of every drive."""

    def get(self):
        return getattr(self, attr)

    def set_(self, value) -> None:
        setattr(self, attr, value)
        self._amp_changed()

    return property(get, set_, doc=doc)


HEARTBEAT_TOLERANCE = 2.5
"""A drive's heartbeat may be this many producer periods late before the host calls it lost."""


class Cia402Drive:
    """One drive: its configured name, node, rated torque [N m] and motor torque constant [N m / A]."""

    def __init__(self, name: str, node: int, rated_torque_nm: float, torque_constant_nm_per_a: float,
                 heartbeat_ms: int, mode: int = co.MODE_CYCLIC_SYNC_TORQUE):
        if mode not in (co.MODE_CYCLIC_SYNC_TORQUE, co.MODE_CYCLIC_SYNC_POSITION):
            raise ValueError(f"drive {name}: mode {mode!r}: allowed {co.MODE_CYCLIC_SYNC_TORQUE} (CST) or "
                             f"{co.MODE_CYCLIC_SYNC_POSITION} (CSP)")
        self.mode = mode
        self.name = name
        self.node = node
        self.rated_torque_mnm = max(1, round(rated_torque_nm * 1000.0))
        self.permille_per_amp = torque_constant_nm_per_a * 1e6 / self.rated_torque_mnm  # [per mille / A]
        self.heartbeat_ms = heartbeat_ms
        self.consumer_ns = int(HEARTBEAT_TOLERANCE * heartbeat_ms * 1_000_000)
        self.tpdo_id = co.COB_TPDO1 + node
        self.rpdo_id = co.COB_RPDO1 + node
        self.emcy_id = co.COB_EMCY + node
        self.heartbeat_id = co.COB_HEARTBEAT + node
        self._state = State.NOT_READY_TO_SWITCH_ON
        self._heartbeat_lost = False
        self._emcy_code = 0
        self.amp_bits = 0
        """The amplifier's AMP_* bits (amp_status()), recomputed whenever state, heartbeat_lost or emcy_code is
        set: each changes only on an event, and the cycle reads the bits of every drive."""
        self._amp_changed()
        self.statusword = 0
        self.position_counts = 0
        self.fresh = False
        self.last_controlword = co.CW_SHUTDOWN
        self.fault_reset = False
        self.last_heartbeat_ns: int | None = None
        self.nmt_state = co.HB_OPERATIONAL  # as NMT START left it; the heartbeats say otherwise if not
        self.faults: list[str] = []
        self.device_name: str | None = None  # 0x1008, read at setup()
        self.software_version: str | None = None  # 0x100A

    # the amplifier bits' inputs: setting one recomputes amp_bits (_amp_changed)
    state = _amp_input("_state", "The CiA 402 power state of the last statusword.")
    heartbeat_lost = _amp_input("_heartbeat_lost", "No heartbeat for longer than consumer_ns (until the next one).")
    emcy_code = _amp_input("_emcy_code", "The error code of the last EMCY (0 after a fault reset).")

    def setup(self, bus: can.BusABC, host_timeout_ms: int, idle=can_setup.sleep_briefly) -> None:
        """The SDO/NMT set-up of the module docstring; HardwareError naming the object that failed."""
        n, d = self.node, self.name
        can_setup.send(bus, co.COB_NMT, co.NMT.pack(co.NMT_PRE_OPERATIONAL, n), d)
        device_type = can_setup.sdo_upload(bus, n, co.OD_DEVICE_TYPE, 0, d, idle)
        if device_type & 0xFFFF != 402:
            raise HardwareError(f"{d}: device type 0x{device_type:08x} is not a CiA 402 drive (profile "
                                f"{device_type & 0xFFFF}, need 402)")
        self.device_name = can_setup.sdo_upload_string(bus, n, co.OD_DEVICE_NAME, 0, d, idle)
        self.software_version = can_setup.sdo_upload_string(bus, n, co.OD_SOFTWARE_VERSION, 0, d, idle)
        self._set_rated_torque(bus, idle)
        writes = [(co.OD_MODES_OF_OPERATION, 0, self.mode, 1)]
        target = co.MAP_TARGET_TORQUE if self.mode == co.MODE_CYCLIC_SYNC_TORQUE else co.MAP_TARGET_POSITION
        for comm, mapping, cob, entries in ((co.OD_RPDO1_COMM, co.OD_RPDO1_MAP, self.rpdo_id,
                                             (co.MAP_CONTROLWORD, target)),
                                            (co.OD_TPDO1_COMM, co.OD_TPDO1_MAP, self.tpdo_id,
                                             (co.MAP_STATUSWORD, co.MAP_POSITION_ACTUAL))):
            writes += [(comm, 1, 0x80000000 | cob, 4), (mapping, 0, 0, 1)]
            writes += [(mapping, 1 + k, e, 4) for k, e in enumerate(entries)]
            writes += [(mapping, 0, len(entries), 1), (comm, 2, co.PDO_TRANSMISSION_SYNC, 1), (comm, 1, cob, 4)]
        writes += [(co.OD_HEARTBEAT_PRODUCER, 0, self.heartbeat_ms, 2),
                   (co.OD_HEARTBEAT_CONSUMER, 1, co.HOST_NODE_ID << 16 | host_timeout_ms, 4)]
        for index, sub, value, size in writes:
            can_setup.sdo_download(bus, n, index, sub, value, size, d, idle)
        self.statusword = can_setup.sdo_upload(bus, n, co.OD_STATUSWORD, 0, d, idle)
        self.state = co.state_of(self.statusword)
        can_setup.send(bus, co.COB_NMT, co.NMT.pack(co.NMT_START, n), d)

    def _set_rated_torque(self, bus: can.BusABC, idle) -> None:
        """Write 0x6076; a drive where it is read-only (the motor's datum) must already hold the configured
        value, since target torque is per mille of it."""
        try:
            can_setup.sdo_download(bus, self.node, co.OD_RATED_TORQUE, 0, self.rated_torque_mnm, 4, self.name, idle)
        except can_setup.SdoAbort as exc:
            if exc.code != co.SDO_ABORT_READ_ONLY:
                raise
            held = can_setup.sdo_upload(bus, self.node, co.OD_RATED_TORQUE, 0, self.name, idle)
            if held != self.rated_torque_mnm:
                raise HardwareError(f"{self.name}: rated torque 0x6076 is {held} mN m in the drive (read-only), the "
                                    f"config says rated_torque_nm = {self.rated_torque_mnm / 1000:g}; allowed: the "
                                    f"drive's value, {held / 1000:g}") from exc

    # --- cycle ---------------------------------------------------------------------------------------------

    def on_tpdo(self, data: bytes) -> None:
        sw, pos = _unpack_tpdo1(data)
        self.statusword = sw
        self.position_counts = pos
        self.fresh = True
        state = _STATE_BY_BITS[sw & _STATE_BITS]  # co.state_of without the call: every drive, every cycle
        if state is not self._state:
            if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                self.faults.append(f"drive entered {state.name} (statusword 0x{sw:04x})")
            self.state = state

    def on_emcy(self, data: bytes) -> None:
        code, register, _ = co.EMCY.unpack(data)
        self.emcy_code = code
        if code != co.EMCY_NO_ERROR:
            self.faults.append(f"EMCY 0x{code:04x} {co.describe_emcy(code)}, error register 0x{register:02x}")

    def on_heartbeat(self, data: bytes, t_ns: int) -> None:
        state = data[0]
        self.last_heartbeat_ns = t_ns
        if self._heartbeat_lost:
            self.heartbeat_lost = False
        if state == self.nmt_state:
            return  # a persisting state is reported once
        self.nmt_state = state
        if state == co.HB_BOOTUP:
            self.faults.append("drive rebooted (boot-up heartbeat)")
        elif state != co.HB_OPERATIONAL:
            self.faults.append(f"heartbeat reports NMT state 0x{state:02x}, not OPERATIONAL")

    def supervise(self, t_ns: int) -> None:
        """Heartbeat consumer: a drive silent for longer than consumer_ns is a fault (once per loss)."""
        if self.last_heartbeat_ns is None:
            self.last_heartbeat_ns = t_ns  # supervision starts with the first cycle
        elif not self._heartbeat_lost and t_ns - self.last_heartbeat_ns > self.consumer_ns:
            self.heartbeat_lost = True
            self.faults.append(f"heartbeat lost: none for {(t_ns - self.last_heartbeat_ns) / 1e6:.0f} ms "
                               f"(producer {self.heartbeat_ms} ms)")

    def amp_status(self) -> int:
        """The AMP_* bits of the drive's state, heartbeat and last EMCY (amp_bits)."""
        return self.amp_bits

    def _amp_changed(self) -> None:
        # an EMCY with an error code stands for a fault until a fault reset, even before the statusword (sent
        # only on SYNC) shows it: the drive has already cut its current
        state, code = self._state, self._emcy_code
        faulted = (state in (State.FAULT, State.FAULT_REACTION_ACTIVE) or self._heartbeat_lost
                   or code != co.EMCY_NO_ERROR)
        bits = AMP_FAULT if faulted else AMP_ENABLED if state == State.OPERATION_ENABLED else 0
        if code >> 8 == 0x23:
            bits |= AMP_OVER_CURRENT
        if code == co.EMCY_HEARTBEAT:
            bits |= AMP_WATCHDOG
        self.amp_bits = bits

    def rpdo(self, enable: bool, current_a: float) -> bytes:
        """RPDO1 payload of this cycle: one state-machine step toward enabled (or not) and the torque
        setpoint (0 unless OPERATION ENABLED), clamped to the i16 range."""
        if enable and self._state is _OPERATION_ENABLED:
            # the cycle's common case in one branch: host_controlword's answer without the call, then the torque
            self.fault_reset = False
            self.last_controlword = _CW_ENABLE_OPERATION
            x = current_a * self.permille_per_amp
            return _pack_rpdo1(_CW_ENABLE_OPERATION, 32767 if x >= 32767 else -32768 if x <= -32768
                               else round(x) if x == x else 0)  # NaN: no torque
        cw = co.host_controlword(self.state, enable, self.last_controlword, self.fault_reset)
        if cw == co.CW_FAULT_RESET:
            self.emcy_code = 0
        self.fault_reset = False  # one chance per activate(): a drive that faults later stays in FAULT
        self.last_controlword = cw
        return _pack_rpdo1(cw, 0)  # no torque unless OPERATION ENABLED

    def rpdo_position(self, enable: bool, target_counts: int) -> bytes:
        """RPDO1 payload of a CSP drive: one state-machine step toward enabled (or not) and the target position
        [counts] (the caller sends the position actual while not enabled: CSP takes the target at once)."""
        cw = co.host_controlword(self.state, enable, self.last_controlword, self.fault_reset)
        self.fault_reset = False
        if cw == co.CW_FAULT_RESET:
            self.emcy_code = 0
        self.last_controlword = cw
        target = 2147483647 if target_counts > 2147483647 else -2147483648 if target_counts < -2147483648 else target_counts
        return co.RPDO1_CSP.pack(cw, target)
