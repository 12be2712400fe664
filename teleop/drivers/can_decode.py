"""A CAN frame of one configured bus in words: its name (SYNC, TPDO1 of a drive, JR3 FORCES, ...) and its fields,
decoded with the stack's own codecs (cia402_codec, jr3_codec). For `teleop diag bus`, never the cycle.

The bus's devices decide what an id means: node n's 0x600 + n is an SDO request to a drive but the FORCES frame
of a JR3 bridge. A frame that fits no device, or whose payload has the wrong length, decodes to name "unknown"
or a field "error" instead of raising: the monitor counts it and goes on.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from teleop.drivers import cia402_codec as co
from teleop.drivers import jr3_codec as jc
from teleop.drivers.hardware_config import HardwareConfig

NMT_COMMANDS = {co.NMT_START: "start", co.NMT_STOP: "stop", co.NMT_PRE_OPERATIONAL: "pre-operational",
                co.NMT_RESET_NODE: "reset node", co.NMT_RESET_COMMUNICATION: "reset communication"}
NMT_STATES = {co.HB_BOOTUP: "bootup", co.HB_STOPPED: "stopped", co.HB_OPERATIONAL: "operational",
              co.HB_PRE_OPERATIONAL: "pre-operational"}
_CANOPEN_FUNCTIONS = {co.COB_EMCY: "EMCY", co.COB_TPDO1: "TPDO1", co.COB_RPDO1: "RPDO1",
                      co.COB_SDO_RESPONSE: "SDO response", co.COB_SDO_REQUEST: "SDO request",
                      co.COB_HEARTBEAT: "heartbeat"}
_JR3_OPS = {jc.OP_SYNC: "JR3 SYNC", jc.OP_ACK: "JR3 ACK", jc.OP_START_SYNC: "JR3 START_SYNC",
            jc.OP_START_ASYNC: "JR3 START_ASYNC", jc.OP_STOP: "JR3 STOP", jc.OP_ZERO: "JR3 ZERO",
            jc.OP_SET_FILTER: "JR3 SET_FILTER", jc.OP_GET_STATE: "JR3 GET_STATE",
            jc.OP_GET_FS_FORCES: "JR3 GET_FS_FORCES", jc.OP_GET_FS_MOMENTS: "JR3 GET_FS_MOMENTS",
            jc.OP_RESET: "JR3 RESET", jc.OP_FORCES: "JR3 forces", jc.OP_MOMENTS: "JR3 moments",
            jc.OP_BOOTUP: "JR3 bootup"}
HOST = "host"


@dataclass(frozen=True)
class Decoded:
    """One frame in words: `name` (e.g. "TPDO1"), the configured `device` it is from or for (None: the whole
    bus, e.g. SYNC), and its `fields` (e.g. statusword, cia402_state, position_counts)."""

    name: str
    device: str | None
    fields: dict = field(default_factory=dict)


class BusDecoder:
    """Decodes the frames of one configured bus of `hw`, in arrival order (JR3 full scales are learnt from the
    GET_FS exchanges seen: after them the JR3 frames carry fx_n ... mz_nm beside the counts)."""

    def __init__(self, hw: HardwareConfig, bus_name: str):
        self._drives = {d.node_id: d.name for d in hw.devices if d.bus == bus_name and d.role == "drive"}
        self._jr3 = {d.node_id: d.name for d in hw.devices if d.bus == bus_name and d.role == "jr3"}
        # the bridge reports its full scales only when asked (GET_FS_*, answered by an ACK that does not say
        # which): the requests and answers seen give [N] and [N m] per count from then on
        self._fs_asked: dict[str, int] = {}
        self._fs: dict[str, dict[int, tuple[int, int, int]]] = {}
        self._lsb: dict[str, tuple[float, ...]] = {}

    def decode(self, can_id: int, data: bytes) -> Decoded:
        """A classic data frame with an 11-bit id; never raises."""
        try:
            return self._decode(can_id, data)
        except struct.error as exc:  # a payload of the wrong length: named, counted by the caller
            return Decoded(self._name_only(can_id), None, {"error": f"{len(data)}-byte payload: {exc}"})

    def _name_only(self, can_id: int) -> str:
        node = can_id & co.NODE_MASK
        if node in self._jr3:
            return _JR3_OPS.get(can_id & jc.OP_MASK, "unknown")
        return _CANOPEN_FUNCTIONS.get(can_id & 0x780, "unknown")

    def _decode(self, cid: int, data: bytes) -> Decoded:
        if cid == co.COB_NMT:
            command, node = co.NMT.unpack(data)
            target = "every node" if node == 0 else self._drives.get(node, f"node {node}")
            return Decoded("NMT", None, {"command": NMT_COMMANDS.get(command, f"0x{command:02x}"), "node": node,
                                         "target": target})
        if cid == co.COB_SYNC:
            return Decoded("SYNC", None, {})
        function, node = cid & 0x780, cid & co.NODE_MASK
        if node in self._jr3:
            return self._jr3_frame(function, self._jr3[node], data)
        if node == co.HOST_NODE_ID and function == co.COB_HEARTBEAT:
            (state,) = co.HEARTBEAT.unpack(data)
            return Decoded("heartbeat", HOST, {"nmt_state": NMT_STATES.get(state, f"0x{state:02x}")})
        device = self._drives.get(node)
        if device is None or function not in _CANOPEN_FUNCTIONS:
            return Decoded("unknown", None, {"data": data.hex()})
        name = _CANOPEN_FUNCTIONS[function]
        if function == co.COB_TPDO1:
            statusword, position = co.TPDO1.unpack(data)
            return Decoded(name, device, {"statusword": statusword, "cia402_state": co.state_of(statusword).name,
                                          "position_counts": position})
        if function == co.COB_RPDO1:
            if len(data) == co.RPDO1_CSP.size:  # a drive in cyclic synchronous position mode (the camera head)
                controlword, target = co.RPDO1_CSP.unpack(data)
                return Decoded(name, device, {"controlword": controlword, "target_position_counts": target})
            controlword, torque = co.RPDO1.unpack(data)
            return Decoded(name, device, {"controlword": controlword, "target_torque_permille": torque})
        if function == co.COB_EMCY:
            code, register, manufacturer = co.EMCY.unpack(data)
            return Decoded(name, device, {"error_code": code, "error_register": register,
                                          "description": "no error (reset)" if code == co.EMCY_NO_ERROR
                                          else co.describe_emcy(code),
                                          "register_bits": describe_error_register(register),
                                          "manufacturer": manufacturer.hex()})
        if function == co.COB_HEARTBEAT:
            (state,) = co.HEARTBEAT.unpack(data)
            return Decoded(name, device, {"nmt_state": NMT_STATES.get(state, f"0x{state:02x}")})
        if len(data) == co.SDO.size:  # another length: SDO.unpack below names it
            cs = data[0]
            if function == co.COB_SDO_REQUEST and cs & 0xE0 == co.SDO_UPLOAD_SEGMENT_REQUEST:
                return Decoded(name, device, {"command": cs, "segment_request": True, "toggle": (cs >> 4) & 1})
            if function == co.COB_SDO_RESPONSE and cs & 0xE0 == 0x00:  # a segment of an upload: no index
                toggle, chunk, last = co.unpack_sdo_upload_segment(data)
                return Decoded(name, device, {"command": cs, "segment": True, "toggle": toggle, "data": chunk.hex(),
                                              "text": chunk.decode("ascii", "replace"), "last": last})
        cs, index, sub, payload = co.SDO.unpack(data)
        fields = {"command": cs, "index": index, "subindex": sub}
        if cs == co.SDO_UPLOAD_SEGMENTED:
            fields["size"] = int.from_bytes(payload, "little")  # the segments follow
        elif cs == co.SDO_ABORT:
            fields["abort_code"] = int.from_bytes(payload, "little")
        elif cs & 0xE0 in (0x20, 0x40) and cs & 0x02:  # expedited download request / upload response
            fields["value"] = co.sdo_data(cs, payload)[0]
        return Decoded(name, device, fields)

    def _jr3_frame(self, op: int, device: str, data: bytes) -> Decoded:
        name = _JR3_OPS.get(op)
        if name is None:
            return Decoded("unknown", device, {"data": data.hex()})
        if op in (jc.OP_FORCES, jc.OP_MOMENTS):
            c0, c1, c2, counter = jc.unpack_axes(data)
            axes = ("fx", "fy", "fz") if op == jc.OP_FORCES else ("mx", "my", "mz")
            fields = {f"{a}_counts": c for a, c in zip(axes, (c0, c1, c2))} | {"frame_counter": counter}
            lsb = self._lsb.get(device)
            if lsb is not None:  # per axis, before the calibration matrix (which needs both frames)
                first, unit = (0, "n") if op == jc.OP_FORCES else (3, "nm")
                fields |= {f"{a}_{unit}": round(c * lsb[first + i], 6)
                           for i, (a, c) in enumerate(zip(axes, (c0, c1, c2)))}
            return Decoded(name, device, fields)
        if op in (jc.OP_GET_FS_FORCES, jc.OP_GET_FS_MOMENTS):
            self._fs_asked[device] = op
        if op == jc.OP_ACK and len(data) == jc.ACK_FULL_SCALES.size:
            state, fs0, fs1, fs2 = jc.unpack_full_scales(data)
            asked = self._fs_asked.pop(device, None)
            if asked is not None:
                self._fs.setdefault(device, {})[asked] = (fs0, fs1, fs2)
                fs = self._fs[device]
                if len(fs) == 2 and all(fs[jc.OP_GET_FS_FORCES] + fs[jc.OP_GET_FS_MOMENTS]):
                    self._lsb[device] = tuple(jc.lsb_per_count(fs[jc.OP_GET_FS_FORCES],
                                                               fs[jc.OP_GET_FS_MOMENTS]).tolist())
            return Decoded(name, device, {"state": state, "full_scales": [fs0, fs1, fs2]})
        if op == jc.OP_ACK and len(data) == jc.ACK_STATE.size:
            return Decoded(name, device, {"state": jc.ACK_STATE.unpack(data)[0]})
        if op in (jc.OP_START_SYNC, jc.OP_SET_FILTER) and len(data) == jc.CUTOFF.size:
            return Decoded(name, device, {"cutoff_hz": jc.unpack_cutoff(data)})
        return Decoded(name, device, {"data": data.hex()} if data else {})


_REGISTER_BITS = ("generic", "current", "voltage", "temperature", "communication", "device profile", "reserved",
                  "manufacturer")


def describe_error_register(register: int) -> list[str]:
    """Names of the bits set in a CiA 301 error register 0x1001 (bit 0 generic ... bit 7 manufacturer)."""
    return [name for bit, name in enumerate(_REGISTER_BITS) if register >> bit & 1]
