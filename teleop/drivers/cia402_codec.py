"""CANopen (CiA 301) and CiA 402 frames of our drives, defined once: ids, payloads, the statusword states.

Used by the host driver (cia402_drive.py), the drive simulator (sim_hw/cia402_drive_sim.py), the DBC file and
the tests. Classic CAN, 11-bit ids, little-endian payloads (DESIGN.md §4):

    NMT       0x000           [command u8, node u8] (node 0: every node)
    SYNC      0x080           empty
    EMCY      0x080 + node    [error code u16, error register u8, 5 bytes manufacturer]
    TPDO1     0x180 + node    [statusword 0x6041 u16, position actual 0x6064 i32]     (6 bytes)
    RPDO1     0x200 + node    [controlword 0x6040 u16, target torque 0x6071 i16]      (4 bytes, CST)
                              [controlword 0x6040 u16, target position 0x607A i32]    (6 bytes, CSP)
    SDO       0x600 + node request, 0x580 + node response: expedited transfers (objects <= 4 bytes), and
              segmented uploads (strings such as 0x1008 device name, 0x100A software version): an
              initiate answer with the size, then segments of 7 bytes, each asked for with a toggle bit
    heartbeat 0x700 + node    [NMT state u8]

The arm's joints run cyclic synchronous torque (CST, 0x6060 = 10); the camera head's drives cyclic synchronous
position (CSP, 0x6060 = 8), whose target position is in the same encoder counts as the position actual.
Target torque is in per mille of the rated torque 0x6076 (u32, mN m), as CiA 402 defines it.
The host produces its own heartbeat as node HOST_NODE_ID; each drive's consumer 0x1016 watches it.
All functions are real-time safe: struct.Struct compiled once, fixed sizes, no allocation beyond the result.
"""

from __future__ import annotations

import enum
import struct

NODE_MASK = 0x7F
HOST_NODE_ID = 0x7F
"""The host's own node id: its heartbeat is 0x77F. No device on a bus may use it."""

COB_NMT = 0x000
COB_SYNC = 0x080
COB_EMCY = 0x080
COB_TPDO1 = 0x180
COB_RPDO1 = 0x200
COB_SDO_RESPONSE = 0x580
COB_SDO_REQUEST = 0x600
COB_HEARTBEAT = 0x700

TPDO1 = struct.Struct("<Hi")  # statusword, position actual [counts]
RPDO1 = struct.Struct("<Hh")  # controlword, target torque [per mille of rated torque]
RPDO1_CSP = struct.Struct("<Hi")  # controlword, target position [counts]
EMCY = struct.Struct("<HB5s")  # error code, error register, manufacturer bytes
NMT = struct.Struct("<BB")  # command, node
HEARTBEAT = struct.Struct("<B")  # NMT state
SDO = struct.Struct("<BHB4s")  # command specifier, index, subindex, data

# object dictionary entries we use
OD_DEVICE_TYPE = 0x1000
OD_ERROR_REGISTER = 0x1001
OD_HEARTBEAT_CONSUMER = 0x1016  # sub 1: (producer node << 16) | consumer time [ms]
OD_HEARTBEAT_PRODUCER = 0x1017  # u16 [ms]
OD_RPDO1_COMM = 0x1400
OD_RPDO1_MAP = 0x1600
OD_TPDO1_COMM = 0x1800
OD_TPDO1_MAP = 0x1A00
OD_ERROR_CODE = 0x603F
OD_CONTROLWORD = 0x6040
OD_STATUSWORD = 0x6041
OD_MODES_OF_OPERATION = 0x6060
OD_MODES_DISPLAY = 0x6061
OD_POSITION_ACTUAL = 0x6064
OD_TARGET_TORQUE = 0x6071
OD_TARGET_POSITION = 0x607A  # i32 [counts]
OD_RATED_TORQUE = 0x6076  # u32 [mN m]

MODE_CYCLIC_SYNC_TORQUE = 10
MODE_CYCLIC_SYNC_POSITION = 8
DEVICE_TYPE_SERVO = 0x00020192  # CiA 402, servo drive
PDO_TRANSMISSION_SYNC = 1  # transmission type: on every SYNC

# PDO mapping entries: index << 16 | sub << 8 | bit length
MAP_CONTROLWORD = OD_CONTROLWORD << 16 | 16
MAP_TARGET_TORQUE = OD_TARGET_TORQUE << 16 | 16
MAP_TARGET_POSITION = OD_TARGET_POSITION << 16 | 32
MAP_STATUSWORD = OD_STATUSWORD << 16 | 16
MAP_POSITION_ACTUAL = OD_POSITION_ACTUAL << 16 | 32

# NMT
NMT_START = 0x01
NMT_STOP = 0x02
NMT_PRE_OPERATIONAL = 0x80
NMT_RESET_NODE = 0x81
NMT_RESET_COMMUNICATION = 0x82
HB_BOOTUP = 0x00
HB_STOPPED = 0x04
HB_OPERATIONAL = 0x05
HB_PRE_OPERATIONAL = 0x7F

# EMCY error codes (CiA 301 / 402) and error register bits
EMCY_NO_ERROR = 0x0000
EMCY_OVER_CURRENT = 0x2310
EMCY_DEVICE_HARDWARE = 0x5000
EMCY_POSITION_SENSOR = 0x7305
EMCY_HEARTBEAT = 0x8130  # life guard / heartbeat consumer error
ERR_REG_GENERIC = 0x01
ERR_REG_CURRENT = 0x02
ERR_REG_COMMUNICATION = 0x10

# SDO command specifiers (expedited only)
SDO_UPLOAD_REQUEST = 0x40
SDO_DOWNLOAD_RESPONSE = 0x60
SDO_ABORT = 0x80
SDO_ABORT_NO_OBJECT = 0x06020000
SDO_ABORT_NO_SUBINDEX = 0x06090011
SDO_ABORT_READ_ONLY = 0x06010002
SDO_ABORT_VALUE_RANGE = 0x06090030
SDO_ABORT_UNSUPPORTED = 0x06010000
SDO_ABORT_COMMAND = 0x05040001
SDO_ABORT_STATE = 0x08000022  # cannot be done in the present device state
SDO_ABORT_TOGGLE = 0x05030000  # toggle bit not alternated
SDO_UPLOAD_SEGMENTED = 0x41  # initiate upload answer: segmented, size in the data
SDO_UPLOAD_SEGMENT_REQUEST = 0x60  # | toggle << 4
SDO_SEGMENT_BYTES = 7
OD_DEVICE_NAME = 0x1008
OD_HARDWARE_VERSION = 0x1009
OD_SOFTWARE_VERSION = 0x100A

# controlword commands (bits 0-3 and 7)
CW_DISABLE_VOLTAGE = 0x0000
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_DISABLE_OPERATION = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_QUICK_STOP = 0x0002
CW_FAULT_RESET = 0x0080


class State(enum.IntEnum):
    """CiA 402 power states; the value is the statusword with only the state bits (0-3, 5, 6) set."""

    NOT_READY_TO_SWITCH_ON = 0x00
    SWITCH_ON_DISABLED = 0x40
    READY_TO_SWITCH_ON = 0x21
    SWITCHED_ON = 0x23
    OPERATION_ENABLED = 0x27
    QUICK_STOP_ACTIVE = 0x07
    FAULT_REACTION_ACTIVE = 0x0F
    FAULT = 0x08


SW_VOLTAGE_ENABLED = 0x0010
SW_WARNING = 0x0080
SW_REMOTE = 0x0200
SW_TARGET_REACHED = 0x0400


def _decode_state(statusword: int) -> State:
    if statusword & 0x4F == 0x00:
        return State.NOT_READY_TO_SWITCH_ON
    if statusword & 0x4F == 0x40:
        return State.SWITCH_ON_DISABLED
    if statusword & 0x4F == 0x0F:
        return State.FAULT_REACTION_ACTIVE
    if statusword & 0x4F == 0x08:
        return State.FAULT
    low = statusword & 0x6F
    for s in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE):
        if low == s.value:
            return s
    return State.NOT_READY_TO_SWITCH_ON  # a pattern CiA 402 does not define: taken as not ready


STATE_BITS = 0x6F
"""The statusword bits that make the power state (0-3, 5, 6)."""
STATE_BY_BITS = tuple(_decode_state(sw) for sw in range(STATE_BITS + 1))
"""state_of's table, indexed by statusword & STATE_BITS."""


def state_of(statusword: int) -> State:
    """The power state a statusword shows (CiA 402 table of statusword bit patterns): one table lookup, as
    the cycle decodes every drive's statusword each period."""
    return STATE_BY_BITS[statusword & STATE_BITS]


def statusword_of(state: State, voltage: bool = True) -> int:
    """The statusword a drive in `state` sends (remote bit set; voltage-enabled bit when powered)."""
    return int(state) | SW_REMOTE | (SW_VOLTAGE_ENABLED if voltage and state != State.SWITCH_ON_DISABLED else 0)


def device_transition(state: State, controlword: int, previous_controlword: int) -> State:
    """The drive's next state after a controlword (CiA 402 transitions 2-12, 15); FAULT leaves only on a rising
    edge of bit 7 (fault reset), FAULT REACTION ACTIVE only by the drive itself."""
    if state == State.FAULT:
        if controlword & 0x80 and not previous_controlword & 0x80:
            return State.SWITCH_ON_DISABLED
        return state
    if state in (State.FAULT_REACTION_ACTIVE, State.NOT_READY_TO_SWITCH_ON):
        return state
    if not controlword & 0x02:  # disable voltage (7, 9, 10, 12)
        return State.SWITCH_ON_DISABLED
    if not controlword & 0x04:  # quick stop (7, 10, 11)
        return State.QUICK_STOP_ACTIVE if state == State.OPERATION_ENABLED else State.SWITCH_ON_DISABLED
    if state == State.QUICK_STOP_ACTIVE:
        return state  # leaves by disable voltage (12) only
    cmd = controlword & 0x0F
    if cmd == CW_SHUTDOWN:  # 2, 6, 8
        return State.READY_TO_SWITCH_ON
    if cmd == CW_SWITCH_ON:  # 3, 5
        return State.SWITCHED_ON if state != State.SWITCH_ON_DISABLED else state
    if cmd == CW_ENABLE_OPERATION:  # 4 (and 3 + 4 from ready to switch on)
        return State.OPERATION_ENABLED if state != State.SWITCH_ON_DISABLED else state
    return state


def host_controlword(state: State, enable: bool, previous_controlword: int, fault_reset: bool) -> int:
    """The controlword that moves a drive one step toward OPERATION ENABLED (enable) or READY TO SWITCH ON.

    One step per cycle, never a wait. In FAULT it sends a rising edge of bit 7 when fault_reset (alternating
    0x00 and 0x80 over two cycles), else disable voltage.
    """
    if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
        if fault_reset and state == State.FAULT and not previous_controlword & CW_FAULT_RESET:
            return CW_FAULT_RESET
        return CW_DISABLE_VOLTAGE
    if not enable:
        return CW_SHUTDOWN if state != State.QUICK_STOP_ACTIVE else CW_DISABLE_VOLTAGE
    if state == State.SWITCH_ON_DISABLED:
        return CW_SHUTDOWN
    if state == State.READY_TO_SWITCH_ON:
        return CW_SWITCH_ON
    if state in (State.SWITCHED_ON, State.OPERATION_ENABLED):
        return CW_ENABLE_OPERATION
    return CW_DISABLE_VOLTAGE  # quick stop active, not ready: back to switch on disabled first


def cob_id(function: int, node: int) -> int:
    """11-bit id of a function code (COB_*) for a node 1..127."""
    if not 1 <= node <= NODE_MASK:
        raise ValueError(f"CANopen node id {node!r}: allowed 1..127")
    return function + node


def pack_sdo_download(index: int, subindex: int, value: int, size: int) -> bytes:
    """Expedited SDO download request of a `size`-byte (1, 2 or 4) value (its two's complement if negative)."""
    cs = 0x23 | ((4 - size) << 2)
    return SDO.pack(cs, index, subindex, (value & ((1 << (8 * size)) - 1)).to_bytes(4, "little"))


def pack_sdo_upload_request(index: int, subindex: int) -> bytes:
    return SDO.pack(SDO_UPLOAD_REQUEST, index, subindex, bytes(4))


def pack_sdo_upload_response(index: int, subindex: int, value: int, size: int) -> bytes:
    cs = 0x43 | ((4 - size) << 2)
    return SDO.pack(cs, index, subindex, (value & ((1 << (8 * size)) - 1)).to_bytes(4, "little"))


def pack_sdo_upload_response_bytes(index: int, subindex: int, data: bytes) -> bytes:
    """The initiate upload answer of an object of `data` bytes: expedited up to 4 bytes, else segmented (the
    size; the data follow in segments)."""
    if len(data) <= 4:
        return SDO.pack(0x43 | ((4 - len(data)) << 2), index, subindex, bytes(data).ljust(4, b"\0"))
    return SDO.pack(SDO_UPLOAD_SEGMENTED, index, subindex, len(data).to_bytes(4, "little"))


def pack_sdo_upload_segment_request(toggle: int) -> bytes:
    return bytes((SDO_UPLOAD_SEGMENT_REQUEST | (toggle & 1) << 4,)) + bytes(7)


def pack_sdo_upload_segment(toggle: int, chunk: bytes, last: bool) -> bytes:
    """One upload segment: up to 7 bytes of data, the toggle of the request it answers, last or not."""
    if len(chunk) > SDO_SEGMENT_BYTES or (not last and len(chunk) != SDO_SEGMENT_BYTES):
        raise ValueError(f"SDO segment of {len(chunk)} bytes: allowed 7, or 0-7 in the last one")
    unused = SDO_SEGMENT_BYTES - len(chunk)
    return bytes(((toggle & 1) << 4 | unused << 1 | (1 if last else 0),)) + bytes(chunk) + bytes(unused)


def unpack_sdo_upload_segment(payload: bytes) -> tuple[int, bytes, bool]:
    """(toggle, data bytes, last) of an 8-byte upload segment; ValueError when it is not one (an abort, say)."""
    if len(payload) != 8 or payload[0] & 0xE0:
        raise ValueError(f"not an SDO upload segment: {bytes(payload).hex()}")
    cs = payload[0]
    return (cs >> 4) & 1, bytes(payload[1:8 - ((cs >> 1) & 0x7)]), bool(cs & 1)


def pack_sdo_download_response(index: int, subindex: int) -> bytes:
    return SDO.pack(SDO_DOWNLOAD_RESPONSE, index, subindex, bytes(4))


def pack_sdo_abort(index: int, subindex: int, code: int) -> bytes:
    return SDO.pack(SDO_ABORT, index, subindex, code.to_bytes(4, "little"))


def sdo_data(cs: int, data: bytes) -> tuple[int, int]:
    """(unsigned value, size in bytes) of an expedited SDO payload: size from bits 2-3 when bit 0 says it is
    indicated, else 4."""
    size = 4 - ((cs >> 2) & 0x3) if cs & 0x01 else 4
    return int.from_bytes(data[:size], "little"), size


def pack_emcy(code: int, register: int, manufacturer: bytes = bytes(5)) -> bytes:
    return EMCY.pack(code, register, manufacturer)


def describe_emcy(code: int) -> str:
    """Words for an EMCY error code."""
    names = {EMCY_OVER_CURRENT: "over-current", EMCY_DEVICE_HARDWARE: "device hardware fault",
             EMCY_POSITION_SENSOR: "position sensor fault", EMCY_HEARTBEAT: "heartbeat of the host lost"}
    if code in names:
        return names[code]
    family = {0x1: "generic", 0x2: "current", 0x3: "voltage", 0x4: "temperature", 0x5: "device hardware",
              0x6: "device software", 0x7: "additional modules", 0x8: "monitoring/communication", 0xF: "additional"}
    return f"{family.get(code >> 12, 'error')} (code 0x{code:04x})"
