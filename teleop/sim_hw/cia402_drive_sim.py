"""A simulated CiA 402 drive in cyclic synchronous torque or position mode, speaking the frames of
drivers/cia402_codec.

What it does, as a real drive does:
- NMT: boots into PRE-OPERATIONAL (boot-up heartbeat first); START, STOP, PRE-OPERATIONAL, RESET NODE and
  RESET COMMUNICATION (the last two restore the object dictionary's defaults and boot again);
- SDO server on the object dictionary entries we use (the OD table below): expedited transfers, and
  segmented uploads of the objects longer than 4 bytes (0x1008 device name, 0x100A software version), the
  toggle bit checked (abort 0x05030000 when not alternated); aborts name the reason with the standard abort
  codes; PDO communication and mapping records are readable by any client (the canopen package reads them);
- RPDO1 (controlword + target torque) is buffered and takes effect on the next SYNC (synchronous RPDO); on
  SYNC, in OPERATIONAL, it applies the controlword (one CiA 402 transition), then sends TPDO1 (statusword +
  position actual); the motor current is target torque / 1000 * rated torque / torque constant while
  OPERATION ENABLED, else 0 with the amplifier off. With RPDO1 mapped to target position 0x607A (CSP, 0x6060
  = 8) it buffers controlword + target position instead; the position loop of such a drive is its owner's
  (sim_hw/camera_head_sim.py), which reads `target_position_counts`;
- heartbeat producer at 0x1017 ms; heartbeat consumer 0x1016: once it has heard the watched node, silence
  longer than the consumer time faults the drive (EMCY 0x8130), so a dead host stops the motors;
- faults (injected): FAULT with an EMCY naming the error; fault reset on a rising edge of controlword bit 7
  sends the EMCY "error reset" (code 0).

Frames to send are appended to `outbox` as (can id, payload); the owner (CanDeviceSet) puts them on the bus.
Times are integer nanoseconds passed in; nothing here sleeps or reads a clock.
"""

from __future__ import annotations

from teleop.drivers import cia402_codec as co
from teleop.drivers.cia402_codec import State
from teleop.drivers.encoder_codec import wrap_int32

_RO, _RW = False, True
DEVICE_NAME = b"teleop simulated CiA 402 CST drive"
HARDWARE_VERSION = b"sim"
SOFTWARE_VERSION = b"teleop cia402_drive_sim 1"


def default_object_dictionary(node_id: int) -> dict[tuple[int, int], list]:
    """(index, sub) -> [value, size in bytes, signed, writable] of a drive at node_id, as after power-on; a
    VISIBLE_STRING's value is its bytes."""
    return {
        (co.OD_DEVICE_TYPE, 0): [co.DEVICE_TYPE_SERVO, 4, False, _RO],
        (co.OD_DEVICE_NAME, 0): [DEVICE_NAME, len(DEVICE_NAME), False, _RO],
        (co.OD_HARDWARE_VERSION, 0): [HARDWARE_VERSION, len(HARDWARE_VERSION), False, _RO],
        (co.OD_SOFTWARE_VERSION, 0): [SOFTWARE_VERSION, len(SOFTWARE_VERSION), False, _RO],
        (co.OD_ERROR_REGISTER, 0): [0, 1, False, _RO],
        (co.OD_HEARTBEAT_CONSUMER, 0): [1, 1, False, _RO],
        (co.OD_HEARTBEAT_CONSUMER, 1): [0, 4, False, _RW],
        (co.OD_HEARTBEAT_PRODUCER, 0): [0, 2, False, _RW],
        (0x1018, 0): [1, 1, False, _RO],
        (0x1018, 1): [0x00000CAF, 4, False, _RO],  # vendor id (simulated)
        (co.OD_RPDO1_COMM, 0): [2, 1, False, _RO],
        (co.OD_RPDO1_COMM, 1): [co.COB_RPDO1 + node_id, 4, False, _RW],
        (co.OD_RPDO1_COMM, 2): [co.PDO_TRANSMISSION_SYNC, 1, False, _RW],
        (co.OD_RPDO1_MAP, 0): [2, 1, False, _RW],
        (co.OD_RPDO1_MAP, 1): [co.MAP_CONTROLWORD, 4, False, _RW],
        (co.OD_RPDO1_MAP, 2): [co.MAP_TARGET_TORQUE, 4, False, _RW],
        (co.OD_TPDO1_COMM, 0): [5, 1, False, _RO],
        (co.OD_TPDO1_COMM, 1): [co.COB_TPDO1 + node_id, 4, False, _RW],
        (co.OD_TPDO1_COMM, 2): [co.PDO_TRANSMISSION_SYNC, 1, False, _RW],
        (co.OD_TPDO1_COMM, 3): [0, 2, False, _RW],
        (co.OD_TPDO1_COMM, 5): [0, 2, False, _RW],
        (co.OD_TPDO1_MAP, 0): [2, 1, False, _RW],
        (co.OD_TPDO1_MAP, 1): [co.MAP_STATUSWORD, 4, False, _RW],
        (co.OD_TPDO1_MAP, 2): [co.MAP_POSITION_ACTUAL, 4, False, _RW],
        (co.OD_ERROR_CODE, 0): [0, 2, False, _RO],
        (co.OD_CONTROLWORD, 0): [0, 2, False, _RW],
        (co.OD_STATUSWORD, 0): [0, 2, False, _RO],
        (co.OD_MODES_OF_OPERATION, 0): [0, 1, True, _RW],
        (co.OD_MODES_DISPLAY, 0): [0, 1, True, _RO],
        (co.OD_POSITION_ACTUAL, 0): [0, 4, True, _RO],
        (co.OD_TARGET_TORQUE, 0): [0, 2, True, _RW],
        (co.OD_TARGET_POSITION, 0): [0, 4, True, _RW],
        (co.OD_RATED_TORQUE, 0): [1000, 4, False, _RW],
    }


# the only PDO layouts this drive implements (what cia402_codec packs): other mappings are refused
_FIXED_MAPS = {(co.OD_RPDO1_MAP, 1): co.MAP_CONTROLWORD, (co.OD_RPDO1_MAP, 2): (co.MAP_TARGET_TORQUE,
                                                                                co.MAP_TARGET_POSITION),
               (co.OD_TPDO1_MAP, 1): co.MAP_STATUSWORD, (co.OD_TPDO1_MAP, 2): co.MAP_POSITION_ACTUAL}


class Cia402DriveSim:
    """One drive at `node_id`; torque_constant_nm_per_a turns its torque setpoint into a motor current [A]."""

    def __init__(self, node_id: int, torque_constant_nm_per_a: float):
        if not 1 <= node_id <= 127:
            raise ValueError(f"drive node id {node_id!r}: allowed 1..127")
        if not torque_constant_nm_per_a > 0:
            raise ValueError(f"torque_constant_nm_per_a {torque_constant_nm_per_a!r}: allowed > 0")
        self.node_id = node_id
        self.torque_constant_nm_per_a = float(torque_constant_nm_per_a)
        self.outbox: list[tuple[int, bytes]] = []
        self.heartbeat_silenced = False
        """Fault injection: the producer stops sending (the host's consumer must notice)."""
        self._boot(0)

    # --- state -------------------------------------------------------------------------------------------

    def _boot(self, t_ns: int) -> None:
        self.od = default_object_dictionary(self.node_id)
        self.nmt = co.HB_PRE_OPERATIONAL
        self._enter(State.SWITCH_ON_DISABLED)  # transition 1, done by the drive after its self-test
        self._cw_applied = 0
        self._rpdo: tuple[int, int] | None = None
        self._upload: list | None = None  # a segmented upload in progress: [data, bytes sent, next toggle, index, sub]
        self._next_heartbeat_ns = t_ns
        self._consumer_last_ns: int | None = None
        self._consumer_tripped = False
        self.outbox.append((co.COB_HEARTBEAT + self.node_id, co.HEARTBEAT.pack(co.HB_BOOTUP)))

    def _get(self, index: int, sub: int = 0) -> int:
        return self.od[(index, sub)][0]

    def _set(self, index: int, sub: int, value: int) -> None:
        self.od[(index, sub)][0] = value

    @property
    def enabled(self) -> bool:
        """The amplifier is on (OPERATION ENABLED in NMT OPERATIONAL)."""
        return self.state == State.OPERATION_ENABLED and self.nmt == co.HB_OPERATIONAL

    @property
    def position_mapped(self) -> bool:
        """RPDO1 carries target position (CSP) rather than target torque."""
        return self._get(co.OD_RPDO1_MAP, 2) == co.MAP_TARGET_POSITION

    @property
    def mode(self) -> int:
        """Modes of operation display 0x6061."""
        return self._get(co.OD_MODES_DISPLAY)

    @property
    def target_position_counts(self) -> int:
        """The CSP target of the last applied RPDO [counts]."""
        return self._get(co.OD_TARGET_POSITION)

    @property
    def current_a(self) -> float:
        """Motor current setpoint [A]: target torque [per mille of rated] through rated torque and kt."""
        if not self.enabled:
            return 0.0
        rated_nm = self._get(co.OD_RATED_TORQUE) * 1e-3
        return self._get(co.OD_TARGET_TORQUE) * 1e-3 * rated_nm / self.torque_constant_nm_per_a

    def _enter(self, state: State) -> None:
        self.state = state
        self._set(co.OD_STATUSWORD, 0, co.statusword_of(state))

    def fault(self, code: int, register: int = co.ERR_REG_GENERIC) -> None:
        """Go to FAULT (amplifier off) and send EMCY(code, register)."""
        if self.state == State.FAULT:
            return
        self._enter(State.FAULT)
        self._set(co.OD_ERROR_CODE, 0, code)
        self._set(co.OD_ERROR_REGISTER, 0, register)
        self.outbox.append((co.COB_EMCY + self.node_id, co.pack_emcy(code, register)))

    def _apply_controlword(self, cw: int) -> None:
        before = self.state
        after = co.device_transition(before, cw, self._cw_applied)
        self._cw_applied = cw
        self._set(co.OD_CONTROLWORD, 0, cw)
        if after != before:
            self._enter(after)
            if before == State.FAULT:  # fault reset: EMCY "error reset"
                self._set(co.OD_ERROR_CODE, 0, 0)
                self._set(co.OD_ERROR_REGISTER, 0, 0)
                self.outbox.append((co.COB_EMCY + self.node_id, co.pack_emcy(co.EMCY_NO_ERROR, 0)))

    # --- frames ----------------------------------------------------------------------------------------

    def receive(self, can_id: int, data: bytes, t_ns: int) -> None:
        """Take one frame from the bus (any id: those not for this drive are ignored)."""
        if can_id == co.COB_NMT:
            if len(data) == 2 and data[1] in (0, self.node_id):
                self._nmt(data[0], t_ns)
        elif can_id == co.COB_SDO_REQUEST + self.node_id:
            if self.nmt != co.HB_STOPPED and len(data) == 8:
                self._sdo(data)
        elif can_id == co.COB_RPDO1 + self.node_id:
            layout = co.RPDO1_CSP if self.position_mapped else co.RPDO1
            if self.nmt == co.HB_OPERATIONAL and len(data) == layout.size:
                self._rpdo = layout.unpack(data)
        else:
            watched = self._get(co.OD_HEARTBEAT_CONSUMER, 1)
            if watched and can_id == co.COB_HEARTBEAT + ((watched >> 16) & 0x7F) and len(data) == 1:
                self._consumer_last_ns = t_ns
                self._consumer_tripped = False

    def sync(self, t_ns: int, position_counts: int) -> None:
        """A SYNC: apply the buffered RPDO (one state transition), then send TPDO1 (in OPERATIONAL)."""
        if self.nmt != co.HB_OPERATIONAL:
            return
        if self._rpdo is not None:
            cw, target = self._rpdo
            self._rpdo = None
            self._set(co.OD_TARGET_POSITION if self.position_mapped else co.OD_TARGET_TORQUE, 0, target)
            self._apply_controlword(cw)
        self._set(co.OD_POSITION_ACTUAL, 0, position_counts)
        self.outbox.append((co.COB_TPDO1 + self.node_id,
                            co.TPDO1.pack(self._get(co.OD_STATUSWORD), wrap_int32(int(position_counts)))))

    def tick(self, t_ns: int) -> None:
        """Time passes: heartbeat producer, heartbeat consumer."""
        period_ms = self._get(co.OD_HEARTBEAT_PRODUCER)
        if period_ms and t_ns >= self._next_heartbeat_ns:
            self._next_heartbeat_ns = t_ns + period_ms * 1_000_000
            if not self.heartbeat_silenced:
                self.outbox.append((co.COB_HEARTBEAT + self.node_id, co.HEARTBEAT.pack(self.nmt)))
        consumer_ms = self._get(co.OD_HEARTBEAT_CONSUMER, 1) & 0xFFFF
        if (consumer_ms and self._consumer_last_ns is not None and not self._consumer_tripped
                and t_ns - self._consumer_last_ns > consumer_ms * 1_000_000):
            self._consumer_tripped = True
            self.fault(co.EMCY_HEARTBEAT, co.ERR_REG_GENERIC | co.ERR_REG_COMMUNICATION)

    def _nmt(self, command: int, t_ns: int) -> None:
        if command == co.NMT_START:
            self.nmt = co.HB_OPERATIONAL
        elif command == co.NMT_STOP:
            self.nmt = co.HB_STOPPED
            if self.state == State.OPERATION_ENABLED:
                self._enter(State.SWITCH_ON_DISABLED)  # no PDOs: the drive must not keep a torque
        elif command == co.NMT_PRE_OPERATIONAL:
            self.nmt = co.HB_PRE_OPERATIONAL
            if self.state == State.OPERATION_ENABLED:
                self._enter(State.SWITCH_ON_DISABLED)
        elif command in (co.NMT_RESET_NODE, co.NMT_RESET_COMMUNICATION):
            self._boot(t_ns)

    def _upload_segment(self, cs: int, reply: int) -> None:
        up = self._upload
        if up is None:
            self.outbox.append((reply, co.pack_sdo_abort(0, 0, co.SDO_ABORT_COMMAND)))
            return
        data, sent, toggle, index, sub = up
        if (cs >> 4) & 1 != toggle:
            self._upload = None
            self.outbox.append((reply, co.pack_sdo_abort(index, sub, co.SDO_ABORT_TOGGLE)))
            return
        chunk = data[sent:sent + co.SDO_SEGMENT_BYTES]
        last = sent + len(chunk) >= len(data)
        self.outbox.append((reply, co.pack_sdo_upload_segment(toggle, chunk, last)))
        self._upload = None if last else [data, sent + len(chunk), toggle ^ 1, index, sub]

    def _sdo(self, data: bytes) -> None:
        cs, index, sub, payload = co.SDO.unpack(data)
        reply = co.COB_SDO_RESPONSE + self.node_id
        if cs & 0xE0 == co.SDO_UPLOAD_SEGMENT_REQUEST:
            self._upload_segment(cs, reply)
            return
        if cs == co.SDO_ABORT:  # the client gave up a transfer
            self._upload = None
            return
        self._upload = None  # a new request ends any transfer in progress
        entry = self.od.get((index, sub))
        if entry is None:
            code = co.SDO_ABORT_NO_SUBINDEX if any(k[0] == index for k in self.od) else co.SDO_ABORT_NO_OBJECT
            self.outbox.append((reply, co.pack_sdo_abort(index, sub, code)))
            return
        value, size, signed, writable = entry
        if cs == co.SDO_UPLOAD_REQUEST:
            if isinstance(value, bytes):
                self.outbox.append((reply, co.pack_sdo_upload_response_bytes(index, sub, value)))
                if len(value) > 4:
                    self._upload = [value, 0, 0, index, sub]
            else:
                self.outbox.append((reply, co.pack_sdo_upload_response(index, sub, value, size)))
            return
        if cs & 0xE0 != 0x20 or not cs & 0x02:  # not an expedited download: segmented transfers unsupported
            self.outbox.append((reply, co.pack_sdo_abort(index, sub, co.SDO_ABORT_COMMAND)))
            return
        if not writable or isinstance(value, bytes):
            self.outbox.append((reply, co.pack_sdo_abort(index, sub, co.SDO_ABORT_READ_ONLY)))
            return
        raw, _ = co.sdo_data(cs, payload)
        raw &= (1 << (8 * size)) - 1
        new = raw - (1 << (8 * size)) if signed and raw >> (8 * size - 1) else raw
        if not self._acceptable(index, sub, new):
            self.outbox.append((reply, co.pack_sdo_abort(index, sub, co.SDO_ABORT_VALUE_RANGE)))
            return
        if index == co.OD_CONTROLWORD:
            self._apply_controlword(new)  # by SDO it acts at once
        else:
            entry[0] = new
            if index == co.OD_MODES_OF_OPERATION:
                self._set(co.OD_MODES_DISPLAY, 0, new)
        self.outbox.append((reply, co.pack_sdo_download_response(index, sub)))

    def _acceptable(self, index: int, sub: int, value: int) -> bool:
        if (index, sub) in _FIXED_MAPS:
            allowed = _FIXED_MAPS[(index, sub)]
            return value in allowed if isinstance(allowed, tuple) else value == allowed
        if index in (co.OD_RPDO1_MAP, co.OD_TPDO1_MAP) and sub == 0:
            return value in (0, 2)
        if index == co.OD_MODES_OF_OPERATION:
            return value in (0, co.MODE_CYCLIC_SYNC_TORQUE, co.MODE_CYCLIC_SYNC_POSITION)
        if index == co.OD_RATED_TORQUE:
            return value > 0
        if index in (co.OD_RPDO1_COMM, co.OD_TPDO1_COMM) and sub == 1:
            return value & 0x7FF == self._get(index, 1) & 0x7FF  # only enabling/disabling, not moving the id
        return True
