"""The drive and JR3 bridge simulators behave as their devices do (CiA 301/402; the JR3 bridge firmware)."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.drivers import cia402_codec as co
from teleop.drivers import jr3_codec as jc
from teleop.sim_hw.cia402_drive_sim import Cia402DriveSim
from teleop.sim_hw.jr3_bridge_sim import SENSOR_FRAME_NS, Jr3BridgeSim

NODE = 4


def _take(dev):
    out, dev.outbox = dev.outbox, []
    return out


def _sdo(drive, payload):
    _take(drive)  # what it sent before (its boot-up heartbeat)
    drive.receive(co.COB_SDO_REQUEST + NODE, payload, 0)
    (cid, answer), = _take(drive)
    assert cid == co.COB_SDO_RESPONSE + NODE
    return co.SDO.unpack(answer)


# --- drive ------------------------------------------------------------------------------------------------

def test_a_drive_boots_with_a_bootup_heartbeat_into_pre_operational_and_sends_no_pdo():
    d = Cia402DriveSim(NODE, 0.05)
    assert _take(d) == [(co.COB_HEARTBEAT + NODE, b"\x00")]
    d.sync(0, 123)
    assert _take(d) == [] and d.state == co.State.SWITCH_ON_DISABLED


def test_sdo_reads_what_it_wrote_and_aborts_name_the_reason():
    d = Cia402DriveSim(NODE, 0.05)
    _take(d)
    assert _sdo(d, co.pack_sdo_download(co.OD_RATED_TORQUE, 0, 400, 4))[0] == co.SDO_DOWNLOAD_RESPONSE
    cs, index, sub, data = _sdo(d, co.pack_sdo_upload_request(co.OD_RATED_TORQUE, 0))
    assert (index, sub, co.sdo_data(cs, data)) == (co.OD_RATED_TORQUE, 0, (400, 4))
    for request, code in ((co.pack_sdo_download(co.OD_STATUSWORD, 0, 0, 2), co.SDO_ABORT_READ_ONLY),
                          (co.pack_sdo_upload_request(0x2000, 0), co.SDO_ABORT_NO_OBJECT),
                          (co.pack_sdo_upload_request(co.OD_TPDO1_COMM, 9), co.SDO_ABORT_NO_SUBINDEX),
                          (co.pack_sdo_download(co.OD_MODES_OF_OPERATION, 0, 9, 1), co.SDO_ABORT_VALUE_RANGE),  # CSV: not implemented
                          (co.pack_sdo_download(co.OD_TPDO1_MAP, 1, co.OD_TARGET_TORQUE << 16 | 16, 4),
                           co.SDO_ABORT_VALUE_RANGE)):
        cs, _, _, data = _sdo(d, request)
        assert cs == co.SDO_ABORT and int.from_bytes(data, "little") == code


def test_an_rpdo_acts_on_the_next_sync_and_the_tpdo_shows_the_new_state():
    d = Cia402DriveSim(NODE, 0.05)
    d.receive(co.COB_NMT, co.NMT.pack(co.NMT_START, NODE), 0)
    _take(d)
    d.receive(co.COB_RPDO1 + NODE, co.RPDO1.pack(co.CW_SHUTDOWN, 0), 0)
    assert d.state == co.State.SWITCH_ON_DISABLED  # not before the SYNC
    d.sync(1, -5)
    (cid, data), = _take(d)
    assert cid == co.COB_TPDO1 + NODE and co.TPDO1.unpack(data) == (co.statusword_of(co.State.READY_TO_SWITCH_ON), -5)


def test_the_heartbeat_consumer_faults_the_drive_when_the_host_falls_silent_and_stops_the_motor():
    d = Cia402DriveSim(NODE, 0.05)
    _sdo(d, co.pack_sdo_download(co.OD_HEARTBEAT_CONSUMER, 1, co.HOST_NODE_ID << 16 | 100, 4))
    d.receive(co.COB_NMT, co.NMT.pack(co.NMT_START, 0), 0)  # node 0: every node
    for cw in (co.CW_SHUTDOWN, co.CW_SWITCH_ON, co.CW_ENABLE_OPERATION):
        d.receive(co.COB_RPDO1 + NODE, co.RPDO1.pack(cw, 500), 0)
        d.sync(0, 0)
    assert d.enabled and d.current_a == pytest.approx(0.5 * 1.0 / 0.05)  # 500 per mille of 1 N m rated
    host_hb = co.COB_HEARTBEAT + co.HOST_NODE_ID
    d.tick(10**9)  # never heard the host yet: the consumer is not armed
    assert d.enabled
    d.receive(host_hb, co.HEARTBEAT.pack(co.HB_OPERATIONAL), 2 * 10**9)
    _take(d)
    d.tick(2 * 10**9 + 100_000_000)
    assert d.enabled  # exactly the consumer time: not yet
    d.tick(2 * 10**9 + 100_000_001)
    assert not d.enabled and d.state == co.State.FAULT and d.current_a == 0.0
    assert (co.COB_EMCY + NODE, co.pack_emcy(co.EMCY_HEARTBEAT, co.ERR_REG_GENERIC | co.ERR_REG_COMMUNICATION)) in _take(d)


def test_nmt_stop_disables_and_reset_restores_the_defaults():
    d = Cia402DriveSim(NODE, 0.05)
    _sdo(d, co.pack_sdo_download(co.OD_HEARTBEAT_PRODUCER, 0, 50, 2))
    d.receive(co.COB_NMT, co.NMT.pack(co.NMT_START, NODE), 0)
    for cw in (co.CW_SHUTDOWN, co.CW_SWITCH_ON, co.CW_ENABLE_OPERATION):
        d.receive(co.COB_RPDO1 + NODE, co.RPDO1.pack(cw, 0), 0)
        d.sync(0, 0)
    d.receive(co.COB_NMT, co.NMT.pack(co.NMT_STOP, NODE), 0)
    assert not d.enabled
    d.receive(co.COB_NMT, co.NMT.pack(co.NMT_RESET_NODE, NODE), 0)
    assert d.od[(co.OD_HEARTBEAT_PRODUCER, 0)][0] == 0 and _take(d)[-1] == (co.COB_HEARTBEAT + NODE, b"\x00")


# --- JR3 bridge ----------------------------------------------------------------------------------------------

def _bridge():
    b = Jr3BridgeSim(NODE, (200, 200, 400), (100, 100, 150))
    assert _take(b) == [(jc.OP_BOOTUP | NODE, b"")]  # power-on only
    return b


def _sample(b, t_ns, counts, error=0):
    b.sync(t_ns, np.array(counts, dtype=np.int16), error)
    (fid, f), (mid, m) = _take(b)
    assert (fid, mid) == (jc.OP_FORCES | NODE, jc.OP_MOMENTS | NODE)
    return jc.unpack_sample(f, m)


def test_the_bridge_answers_sync_before_and_after_start_and_counts_sensor_frames_not_syncs():
    b = _bridge()
    _, n0 = _sample(b, 0, [1] * 6)
    _, n1 = _sample(b, 1_000_000, [1] * 6)
    assert n1 - n0 == 1_000_000 // SENSOR_FRAME_NS  # 7 sensor frames in 1 ms
    b.receive(jc.OP_START_SYNC | NODE, jc.pack_cutoff(125.5), 1_000_000)
    assert b.cutoff_hz == pytest.approx(125.5) and _take(b) == [(jc.OP_ACK | NODE, jc.ACK_STATE.pack(jc.STATE_READY))]
    _, n2 = _sample(b, 2_000_000, [1] * 6)
    assert n2 == 2_000_000 // SENSOR_FRAME_NS


def test_stop_and_reset_restart_the_counter_and_reset_sends_no_bootup():
    b = _bridge()
    _sample(b, 5_000_000, [0] * 6)
    b.receive(jc.OP_RESET | NODE, b"", 5_000_000)
    assert [cid for cid, _ in _take(b)] == [jc.OP_ACK | NODE]
    assert _sample(b, 5_000_000 + SENSOR_FRAME_NS - 1, [0] * 6)[1] == 0
    b.receive(jc.OP_STOP | NODE, b"", 6_000_000)
    _take(b)
    assert _sample(b, 6_000_000 + 3 * SENSOR_FRAME_NS, [0] * 6)[1] == 3


def test_zero_takes_the_next_frame_as_offset_and_stop_or_the_first_start_async_loses_it():
    b = _bridge()
    b.receive(jc.OP_ZERO | NODE, b"", 0)
    _take(b)
    assert _sample(b, 0, [10, -20, 30, 5, 6, 7])[0].tolist() == [0] * 6
    assert _sample(b, 1, [11, -20, 30, 5, 6, 7])[0].tolist() == [1, 0, 0, 0, 0, 0]
    b.receive(jc.OP_START_ASYNC | NODE, jc.START_ASYNC.pack(0, 1000), 2)
    _take(b)
    assert _sample(b, 3, [11, -20, 30, 5, 6, 7])[0].tolist() == [11, -20, 30, 5, 6, 7]
    b.receive(jc.OP_ZERO | NODE, b"", 4)
    _take(b)
    _sample(b, 5, [11, -20, 30, 5, 6, 7])
    b.receive(jc.OP_START_ASYNC | NODE, jc.START_ASYNC.pack(0, 1000), 6)  # not the first: offset kept
    _take(b)
    assert _sample(b, 7, [11, -20, 30, 5, 6, 7])[0].tolist() == [0] * 6
    b.receive(jc.OP_STOP | NODE, b"", 8)
    _take(b)
    assert _sample(b, 9, [11, -20, 30, 5, 6, 7])[0].tolist() == [11, -20, 30, 5, 6, 7]


def test_counts_wrap_at_16_bits_and_a_saturated_axis_sits_at_the_rail():
    b = _bridge()
    b.receive(jc.OP_ZERO | NODE, b"", 0)
    _take(b)
    _sample(b, 0, [-16000, 0, 0, 0, 0, 0])
    assert _sample(b, 1, [16384, 0, 0, 0, 0, 0])[0][0] == ((16384 + 16000 + 0x8000) & 0xFFFF) - 0x8000
    sat = _sample(b, 2, [16384, 0, 0, 0, 0, -16384], jc.ERROR_SATURATED_AXIS[0] | jc.ERROR_SATURATED_AXIS[5])[0]
    assert sat[0] == 16384 and sat[5] == -16384


def test_a_frame_is_for_the_bridge_when_the_low_7_bits_match_and_full_scales_come_back():
    b = _bridge()
    b.receive(jc.OP_GET_FS_FORCES | (NODE + 1), b"", 0)  # another node's
    assert _take(b) == []
    b.receive(jc.OP_GET_FS_FORCES | NODE, b"", 0)
    b.receive(jc.OP_GET_FS_MOMENTS | NODE, b"", 0)
    (_, f), (_, m) = _take(b)
    assert jc.unpack_full_scales(f)[1:] == (200, 200, 400) and jc.unpack_full_scales(m)[1:] == (100, 100, 150)
