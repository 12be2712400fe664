"""`teleop diag bus`: the decoder against the codecs, the monitor against the CAN device simulators driven by a
host in lockstep on python-can's `virtual` bus, captures read back by can.LogReader, and the CLI as a process
listening to `teleop sim-hw` over teleop_ipc while a host drives it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import can
import numpy as np
import pytest

from hil_rigs import HW_DIR, ROOT, LockstepCanRig, ProcessCanRig, bring_up, run_cycles
from teleop.drivers import cia402_codec as co
from teleop.drivers import jr3_codec as jc
from teleop.drivers.can_decode import BusDecoder
from teleop.drivers.hardware_config import load_hardware_config
from teleop.errors import ConfigError
from teleop.rt.bus_monitor import LOG_SUFFIXES, BusMonitor
from teleop.rt.cli import main

SLAVE_CAN = HW_DIR / "slave_can.toml"


@pytest.fixture(scope="module")
def can2():
    """The decoder of the slave's bus can2: drive_wrist_3 at node 1, the JR3 bridge at node 8."""
    return BusDecoder(load_hardware_config(SLAVE_CAN), "can2")


@pytest.mark.parametrize("state", list(co.State))
def test_tpdo1_statusword_decodes_to_the_state_the_drive_sent(can2, state):
    sw = co.statusword_of(state)
    d = can2.decode(co.COB_TPDO1 + 1, co.TPDO1.pack(sw, -123456))
    assert (d.name, d.device) == ("TPDO1", "drive_wrist_3")
    assert d.fields == {"statusword": sw, "cia402_state": state.name, "position_counts": -123456}


def test_emcy_heartbeat_rpdo_sdo_nmt_sync_of_a_drive(can2):
    d = can2.decode(co.COB_EMCY + 1, co.pack_emcy(co.EMCY_OVER_CURRENT, co.ERR_REG_GENERIC | co.ERR_REG_CURRENT))
    assert d.name == "EMCY" and d.fields["error_code"] == 0x2310 and d.fields["description"] == "over-current"
    assert d.fields["register_bits"] == ["generic", "current"]
    beat = can2.decode(co.COB_HEARTBEAT + 1, co.HEARTBEAT.pack(co.HB_OPERATIONAL))
    assert beat.fields == {"nmt_state": "operational"}
    host = can2.decode(co.COB_HEARTBEAT + co.HOST_NODE_ID, co.HEARTBEAT.pack(co.HB_OPERATIONAL))
    assert (host.name, host.device) == ("heartbeat", "host")
    assert can2.decode(co.COB_RPDO1 + 1, co.RPDO1.pack(co.CW_ENABLE_OPERATION, -250)).fields == \
        {"controlword": 0x0F, "target_torque_permille": -250}
    assert can2.decode(co.COB_RPDO1 + 1, co.RPDO1_CSP.pack(co.CW_ENABLE_OPERATION, -70000)).fields == \
        {"controlword": 0x0F, "target_position_counts": -70000}  # a CSP drive's RPDO (the camera head's)
    sdo = can2.decode(co.COB_SDO_REQUEST + 1, co.pack_sdo_download(co.OD_HEARTBEAT_PRODUCER, 0, 50, 2))
    assert sdo.name == "SDO request" and sdo.fields["index"] == 0x1017 and sdo.fields["value"] == 50
    abort = can2.decode(co.COB_SDO_RESPONSE + 1, co.pack_sdo_abort(0x1234, 0, co.SDO_ABORT_NO_OBJECT))
    assert abort.fields["abort_code"] == co.SDO_ABORT_NO_OBJECT
    # a segmented upload (the drive's name at set-up): the initiate answer's size, then segments without index
    start = can2.decode(co.COB_SDO_RESPONSE + 1, co.pack_sdo_upload_response_bytes(co.OD_DEVICE_NAME, 0, b"x" * 20))
    assert start.fields["index"] == co.OD_DEVICE_NAME and start.fields["size"] == 20
    ask = can2.decode(co.COB_SDO_REQUEST + 1, co.pack_sdo_upload_segment_request(1))
    assert ask.fields == {"command": 0x70, "segment_request": True, "toggle": 1}
    seg = can2.decode(co.COB_SDO_RESPONSE + 1, co.pack_sdo_upload_segment(1, b"drive", True))
    assert seg.fields["segment"] and seg.fields["text"] == "drive" and seg.fields["last"] and "index" not in seg.fields
    assert "error" in can2.decode(co.COB_SDO_RESPONSE + 1, b"\x00\x01").fields  # short: named, not raised
    nmt = can2.decode(co.COB_NMT, co.NMT.pack(co.NMT_START, 0))
    assert nmt.name == "NMT" and nmt.fields["command"] == "start" and nmt.fields["target"] == "every node"
    assert can2.decode(co.COB_SYNC, b"").name == "SYNC"


def test_jr3_frames_are_told_from_drive_frames_by_node(can2):
    forces, moments = jc.pack_sample(np.array([100, -200, 16384, -1, 0, 7], dtype=np.int16), 70000)
    f = can2.decode(jc.can_id(jc.OP_FORCES, 8), forces)  # 0x608: an SDO request id for a drive at node 8
    m = can2.decode(jc.can_id(jc.OP_MOMENTS, 8), moments)
    assert (f.name, f.device) == ("JR3 forces", "jr3")
    assert f.fields == {"fx_counts": 100, "fy_counts": -200, "fz_counts": 16384, "frame_counter": 70000 & 0xFFFF}
    assert m.fields == {"mx_counts": -1, "my_counts": 0, "mz_counts": 7, "frame_counter": 70000 & 0xFFFF}
    ack = can2.decode(jc.can_id(jc.OP_ACK, 8), jc.pack_full_scales(0, 200, 200, 400))
    assert ack.fields == {"state": 0, "full_scales": [200, 200, 400]}


def test_jr3_frames_in_physical_units_once_the_full_scales_were_seen():
    dec = BusDecoder(load_hardware_config(SLAVE_CAN), "can2")
    forces, moments = jc.pack_sample(np.array([8192, -16384, 4096, 16384, 0, -8192], dtype=np.int16), 3)
    assert "fx_n" not in dec.decode(jc.can_id(jc.OP_FORCES, 8), forces).fields
    for op, fs in ((jc.OP_GET_FS_FORCES, (200, 300, 400)), (jc.OP_GET_FS_MOMENTS, (200, 100, 50))):
        dec.decode(jc.can_id(op, 8), b"")
        dec.decode(jc.can_id(jc.OP_ACK, 8), jc.pack_full_scales(0, *fs))
    lsb = jc.lsb_per_count((200, 300, 400), (200, 100, 50))
    f = dec.decode(jc.can_id(jc.OP_FORCES, 8), forces).fields
    m = dec.decode(jc.can_id(jc.OP_MOMENTS, 8), moments).fields
    assert (f["fx_n"], f["fy_n"], f["fz_n"]) == (100.0, -300.0, 100.0)  # half, minus full, a quarter of scale
    assert (m["mx_nm"], m["my_nm"], m["mz_nm"]) == (20.0, 0.0, -2.5)  # full scale 200 dN m is 20 N m
    assert np.allclose([f["fx_n"], f["fy_n"], f["fz_n"], m["mx_nm"], m["my_nm"], m["mz_nm"]],
                       jc.decode(np.array([8192, -16384, 4096, 16384, 0, -8192]), lsb))


@pytest.mark.parametrize("can_id, data", [(co.COB_TPDO1 + 1, b"\x01"), (co.COB_EMCY + 1, bytes(9)[:3]),
                                          (jc.can_id(jc.OP_FORCES, 8), bytes(5)), (co.COB_NMT, b"")])
def test_a_payload_of_the_wrong_length_is_named_not_raised(can2, can_id, data):
    d = can2.decode(can_id, data)
    assert "error" in d.fields and d.device is None


def test_an_id_of_no_configured_device_is_unknown(can2):
    assert can2.decode(co.COB_TPDO1 + 5, bytes(6)).name == "unknown"


def _monitored_rig(faults=(), log_path=None):
    rig = LockstepCanRig("slave", faults)
    return rig, BusMonitor(rig.hw, log_path)


def test_monitor_sees_every_device_enabled_and_counts_the_traffic():
    rig, mon = _monitored_rig()
    try:
        mon.drain()
        bring_up(rig)
        mon.drain()
        n = 60
        frames = []
        run_cycles(rig, n, start=rig.k0, on_cycle=lambda k, r: frames.extend(mon.drain()))
        frames += mon.drain()
        s = mon.summary()
    finally:
        mon.close()
        rig.close()
    drives = [d for d in s["devices"] if d["role"] == "drive"]
    assert len(drives) == 7 and all(d["heard"] for d in s["devices"])
    assert {d["cia402_state"] for d in drives} == {"OPERATION_ENABLED"}
    assert {d["nmt_state"] for d in drives} == {"operational"}
    assert s["problems"] == [] and s["emcy"] == []
    # one SYNC per cycle on each of the 3 buses, a TPDO1 and an RPDO1 per drive and cycle, a JR3 pair per cycle
    f = s["frames"]
    cycles = f["SYNC"] / 3
    assert f["SYNC"] % 3 == 0 and cycles >= n
    assert f["TPDO1"] >= 7 * n and f["RPDO1"] >= 7 * n
    assert f["JR3 forces"] == f["JR3 moments"] >= n
    assert all(c["error_frames"] == 0 and c["undecoded_frames"] == 0 for c in s["errors"].values())
    # the host asked the bridge for its full scales at bring-up: the JR3 frames are in physical units
    jr3 = [f.decoded.fields for f in frames if f.decoded.name == "JR3 forces"]
    assert jr3 and all(np.isfinite(x["fz_n"]) for x in jr3)


def test_an_amplifier_fault_is_in_the_emcy_history_and_a_problem():
    rig, mon = _monitored_rig([{"kind": "amplifier_fault", "target": "elbow", "at_s": 0.05}])
    try:
        bring_up(rig)
        run_cycles(rig, 150, start=rig.k0, on_cycle=lambda k, r: mon.drain())
        mon.drain()
        s = mon.summary()
    finally:
        mon.close()
        rig.close()
    faults = [e for e in s["emcy"] if e["error_code"] == co.EMCY_DEVICE_HARDWARE]
    assert faults and faults[0]["device"] == "drive_elbow" and faults[0]["bus"] == "can1"
    assert faults[0]["register_bits"] == ["generic"]
    states = {d["name"]: d["cia402_state"] for d in s["devices"] if d["role"] == "drive"}
    # the faulted drive stays in FAULT; the host keeps the others enabled for the safe state's hold (the shipped
    # hardware.fault_reaction = "hold")
    assert states.pop("drive_elbow") == "FAULT"
    assert set(states.values()) == {"OPERATION_ENABLED"}
    assert s["problems"] == ["drive_elbow: CiA 402 state FAULT"]


@pytest.mark.parametrize("suffix", LOG_SUFFIXES)
def test_capture_is_read_back_by_can_logreader(tmp_path, suffix):
    path = tmp_path / f"capture{suffix}"
    rig, mon = _monitored_rig(log_path=path)
    try:
        bring_up(rig)
        frames = mon.drain()
        run_cycles(rig, 20, start=rig.k0, on_cycle=lambda k, r: frames.extend(mon.drain()))
        frames += mon.drain()
    finally:
        mon.close()
        rig.close()
    back = [m for m in can.LogReader(str(path)) if not m.is_error_frame]
    assert len(back) == len(frames) > 20 * 3
    assert [(m.arbitration_id, bytes(m.data)) for m in back] == [(f.can_id, f.data) for f in frames]


def test_usage_errors_exit_2_naming_the_option(tmp_path, capsys):
    assert main(["diag", "bus", "--config", str(HW_DIR / "slave_io_board.toml"), "--json"]) == 2
    assert "transport 'io_board'" in capsys.readouterr().err
    assert main(["diag", "bus", "--config", str(SLAVE_CAN), "--seconds", "0"]) == 2
    assert "--seconds = 0.0" in capsys.readouterr().err
    hw = load_hardware_config(SLAVE_CAN)
    with pytest.raises(ConfigError, match="extension '.txt' not allowed"):
        BusMonitor(hw, tmp_path / "x.txt")


def test_a_silent_bus_is_exit_1_with_every_device_not_heard(capsys):
    code = main(["diag", "bus", "--config", str(SLAVE_CAN), "--can-interface", "virtual",
                 "--can-channel-prefix", f"silent{os.getpid()}-", "--seconds", "0.05", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1
    assert [d["heard"] for d in out["devices"]] == [False] * 8 and out["frames"] == {}
    assert {"buses", "devices", "emcy", "frames", "errors"} <= out.keys()


def test_cli_process_listens_to_sim_hw_driven_by_a_host(tmp_path):
    rig = ProcessCanRig("slave", tmp_path)
    log = tmp_path / "capture.blf"
    proc = None
    try:
        bring_up(rig)
        k = rig.k0
        for _ in range(40):  # the drives enabled first (a state step per SYNC): then the listener hears them so
            powered = run_cycles(rig, 50, start=k)[-1].powered
            k += 50
            if powered:
                break
        assert powered, (rig.hardware.state, rig.hardware.error)
        proc = subprocess.Popen([sys.executable, "-m", "teleop.rt.cli", "diag", "bus", "--config", str(SLAVE_CAN),
                                 "--can-interface", "teleop_ipc", "--can-channel-prefix", "hil-", "--seconds", "1.5",
                                 "--log", str(log), "--json"], cwd=ROOT, env=rig.env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:  # the host keeps the drives going meanwhile
            run_cycles(rig, 50, start=k)
            k += 50
        out, err = proc.communicate(timeout=10)
        host_state, host_error = rig.hardware.state.value, rig.hardware.error
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        rig.close()
    assert proc.returncode == 0, err + out
    s = json.loads(out)
    assert all(d["heard"] for d in s["devices"])
    assert s["frames"]["SYNC"] > 0 and s["frames"]["TPDO1"] > 0 and s["frames"]["JR3 forces"] > 0
    assert sum(1 for _ in can.LogReader(str(log))) == sum(s["frames"].values())
    drive_states = {d["cia402_state"] for d in s["devices"] if d["role"] == "drive"}
    if drive_states != {"OPERATION_ENABLED"} and host_state != "active":  # the host (this test's process) stalled
        # past its drives' timeouts on this machine
        pytest.skip(f"the host's hardware left ACTIVE ({host_error}); the drives were heard in {sorted(drive_states)}")
    assert drive_states == {"OPERATION_ENABLED"}


def test_live_line_names_bus_id_device_and_fields_in_hex(can2):
    from teleop.rt.bus_monitor import Frame
    from teleop.rt.commands.diag_bus import format_frame

    data = co.TPDO1.pack(co.statusword_of(co.State.FAULT), 42)
    line = format_frame(Frame(12.5, "can2", co.COB_TPDO1 + 1, data, can2.decode(co.COB_TPDO1 + 1, data)))
    assert "can2" in line and " 181 [6] " in line and "TPDO1 drive_wrist_3" in line
    assert "statusword=0x0218" in line and "cia402_state=FAULT" in line and "position_counts=42" in line


def test_bad_frames_from_the_wire_are_counted_not_raised():
    from teleop.drivers.hardware_config import with_can_buses

    hw = with_can_buses(load_hardware_config(SLAVE_CAN), "virtual", f"bad{os.getpid()}-")
    mon = BusMonitor(hw)
    sender = can.Bus(interface="virtual", channel=hw.bus("can1").channel)
    try:
        def std(can_id, data):
            return can.Message(arbitration_id=can_id, is_extended_id=False, data=data)

        for msg in (can.Message(arbitration_id=0x20000080, is_error_frame=True, data=bytes(8)),
                    std(co.COB_TPDO1 + 1, b"\x01\x02"),  # 2 of 6 bytes
                    can.Message(arbitration_id=0x1ABCDEF, is_extended_id=True, data=b"\x00"),
                    std(co.COB_TPDO1 + 9, bytes(6)),  # no device at node 9
                    std(co.COB_HEARTBEAT + 1, co.HEARTBEAT.pack(co.HB_OPERATIONAL))):
            sender.send(msg)
        frames = mon.drain()
    finally:
        sender.shutdown()
        mon.close()
    assert [f.decoded.name for f in frames] == ["error frame", "TPDO1", "unknown", "unknown", "heartbeat"]
    assert mon.errors["can1"]["error_frames"] == 1 and mon.errors["can1"]["undecoded_frames"] == 3
    elbow = next(d for d in mon.devices() if d["name"] == "drive_elbow")
    assert elbow["nmt_state"] == "operational" and elbow["cia402_state"] is None  # the short TPDO1 moved nothing
