"""DBC descriptions of every frame the stack puts on a CAN bus, one file per bus (node ids repeat across buses).

`dbc_for_bus(cfg, bus_name)` writes the DBC text of one configured bus from the same constants the codecs use
(cia402_codec, jr3_codec): NMT, SYNC, the host heartbeat; per drive RPDO1, TPDO1, EMCY, heartbeat, SDO request
and response; per JR3 bridge FORCES, MOMENTS, the commands, ACK and BOOTUP. Values are raw: counts, per mille
of the rated torque, statusword bits; the JR3 counts' physical scale is the sensor's full scale over 16384
(read from the device, so not in the file). `python -m teleop.drivers.can_dbc CONFIG OUTDIR` writes
OUTDIR/<side>_<bus>.dbc for every bus of a hardware config; the shipped files are checked against it by the
tests, and cantools decodes our codecs' frames with them.
"""

from __future__ import annotations

import sys
from pathlib import Path

from teleop.drivers import cia402_codec as co
from teleop.drivers import jr3_codec as jc
from teleop.drivers.hardware_config import HardwareConfig, load_hardware_config

HOST = "host"


def _sig(name, start, length, signed, receivers, unit="", minimum=None, maximum=None) -> str:
    if minimum is None:
        minimum, maximum = (-(1 << (length - 1)), (1 << (length - 1)) - 1) if signed else (0, (1 << length) - 1)
    return (f' SG_ {name} : {start}|{length}@1{"-" if signed else "+"} (1,0) [{minimum}|{maximum}] "{unit}" '
            f'{",".join(receivers)}')


def _msg(can_id, name, length, sender, signals) -> list[str]:
    return [f"BO_ {can_id} {name}: {length} {sender}", *signals, ""]


def dbc_for_bus(cfg: HardwareConfig, bus_name: str) -> str:
    """DBC text of the frames on bus `bus_name` of the config."""
    drives = [d for d in cfg.drives() if d.bus == bus_name]
    jr3 = cfg.jr3_device()
    bridges = [jr3] if jr3 is not None and jr3.bus == bus_name else []
    nodes = [HOST] + [d.name for d in drives] + [b.name for b in bridges]
    devices = nodes[1:] or [HOST]
    out = ['VERSION ""', "", "NS_ :", "", "BS_:", "", f"BU_: {' '.join(nodes)}", ""]
    out += _msg(co.COB_NMT, "NMT", 2, HOST, [_sig("command", 0, 8, False, devices),
                                             _sig("node", 8, 8, False, devices)])
    out += _msg(co.COB_SYNC, "SYNC", 0, HOST, [])
    out += _msg(co.COB_HEARTBEAT + co.HOST_NODE_ID, "HOST_HEARTBEAT", 1, HOST, [_sig("nmt_state", 0, 8, False, devices)])
    for d in drives:
        n, me = d.node_id, [d.name]
        out += _msg(co.COB_RPDO1 + n, f"RPDO1_{d.name}", co.RPDO1.size, HOST,
                    [_sig("controlword", 0, 16, False, me), _sig("target_torque", 16, 16, True, me, "per mille")])
        out += _msg(co.COB_TPDO1 + n, f"TPDO1_{d.name}", co.TPDO1.size, d.name,
                    [_sig("statusword", 0, 16, False, [HOST]), _sig("position_actual", 16, 32, True, [HOST], "counts")])
        out += _msg(co.COB_EMCY + n, f"EMCY_{d.name}", co.EMCY.size, d.name,
                    [_sig("error_code", 0, 16, False, [HOST]), _sig("error_register", 16, 8, False, [HOST]),
                     _sig("manufacturer", 24, 40, False, [HOST])])
        out += _msg(co.COB_HEARTBEAT + n, f"HEARTBEAT_{d.name}", 1, d.name, [_sig("nmt_state", 0, 8, False, [HOST])])
        for cob, kind, sender, rx in ((co.COB_SDO_REQUEST, "SDO_RX", HOST, me), (co.COB_SDO_RESPONSE, "SDO_TX", d.name, [HOST])):
            out += _msg(cob + n, f"{kind}_{d.name}", 8, sender,
                        [_sig("command", 0, 8, False, rx), _sig("index", 8, 16, False, rx),
                         _sig("subindex", 24, 8, False, rx), _sig("data", 32, 32, False, rx)])
    for b in bridges:
        n, me = b.node_id, [b.name]
        for op, kind in ((jc.OP_FORCES, "FORCES"), (jc.OP_MOMENTS, "MOMENTS")):
            axes = ("fx", "fy", "fz") if kind == "FORCES" else ("mx", "my", "mz")
            out += _msg(op | n, f"JR3_{kind}_{b.name}", jc.FRAME_BYTES, b.name,
                        [_sig(a, 16 * k, 16, True, [HOST], "counts") for k, a in enumerate(axes)]
                        + [_sig("frame_counter", 48, 16, False, [HOST])])
        out += _msg(jc.OP_START_SYNC | n, f"JR3_START_SYNC_{b.name}", jc.CUTOFF.size, HOST,
                    [_sig("cutoff", 0, 16, False, me, "0.01 Hz")])
        out += _msg(jc.OP_SET_FILTER | n, f"JR3_SET_FILTER_{b.name}", jc.CUTOFF.size, HOST,
                    [_sig("cutoff", 0, 16, False, me, "0.01 Hz")])
        out += _msg(jc.OP_START_ASYNC | n, f"JR3_START_ASYNC_{b.name}", jc.START_ASYNC.size, HOST,
                    [_sig("cutoff", 0, 16, False, me, "0.01 Hz"), _sig("period", 16, 32, False, me, "us")])
        for op, kind in ((jc.OP_STOP, "STOP"), (jc.OP_ZERO, "ZERO"), (jc.OP_GET_STATE, "GET_STATE"),
                         (jc.OP_GET_FS_FORCES, "GET_FS_FORCES"), (jc.OP_GET_FS_MOMENTS, "GET_FS_MOMENTS"),
                         (jc.OP_RESET, "RESET")):
            out += _msg(op | n, f"JR3_{kind}_{b.name}", 0, HOST, [])
        out += _msg(jc.OP_ACK | n, f"JR3_ACK_{b.name}", jc.ACK_FULL_SCALES.size, b.name,
                    [_sig("state", 0, 8, False, [HOST]), _sig("full_scale_0", 8, 16, False, [HOST]),
                     _sig("full_scale_1", 24, 16, False, [HOST]), _sig("full_scale_2", 40, 16, False, [HOST])])
        out += _msg(jc.OP_BOOTUP | n, f"JR3_BOOTUP_{b.name}", 0, b.name, [])
    out += ['CM_ "Generated by teleop.drivers.can_dbc from the hardware config; values raw (counts, per mille of '
            'rated torque 0x6076). JR3 ACK carries only the state byte except after GET_FS.";', ""]
    out += ["VAL_ %d nmt_state 0 \"boot-up\" 4 \"stopped\" 5 \"operational\" 127 \"pre-operational\" ;"
            % (co.COB_HEARTBEAT + co.HOST_NODE_ID)]
    for d in drives:
        out += ["VAL_ %d nmt_state 0 \"boot-up\" 4 \"stopped\" 5 \"operational\" 127 \"pre-operational\" ;"
                % (co.COB_HEARTBEAT + d.node_id)]
    return "\n".join(out) + "\n"


def write_all(cfg: HardwareConfig, out_dir: Path) -> list[Path]:
    """Write <side>_<bus>.dbc for every bus; the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for bus in cfg.buses:
        p = out_dir / f"{cfg.side}_{bus.name}.dbc"
        p.write_text(dbc_for_bus(cfg, bus.name))
        paths.append(p)
    return paths


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print("usage: python -m teleop.drivers.can_dbc HARDWARE_CONFIG OUT_DIR", file=sys.stderr)
        raise SystemExit(2)
    for written in write_all(load_hardware_config(sys.argv[1]), Path(sys.argv[2])):
        print(written)
