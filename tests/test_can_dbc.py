"""The shipped DBC files describe the frames our codecs make: cantools decodes them to the same values."""

from __future__ import annotations

from pathlib import Path

import cantools
import numpy as np
import pytest

from teleop.drivers import cia402_codec as co
from teleop.drivers import jr3_codec as jc
from teleop.drivers.can_dbc import dbc_for_bus
from teleop.drivers.hardware_config import load_hardware_config

HW = Path(__file__).resolve().parents[1] / "config" / "hardware"
CASES = [(side, bus.name) for side in ("slave", "master") for bus in load_hardware_config(HW / f"{side}_can.toml").buses]


def _load(side, bus):
    return load_hardware_config(HW / f"{side}_can.toml"), cantools.database.load_file(HW / "dbc" / f"{side}_{bus}.dbc")


@pytest.mark.parametrize("side,bus", CASES)
def test_the_shipped_file_is_what_the_config_generates(side, bus):
    cfg = load_hardware_config(HW / f"{side}_can.toml")
    assert (HW / "dbc" / f"{side}_{bus}.dbc").read_text() == dbc_for_bus(cfg, bus)


@pytest.mark.parametrize("side,bus", CASES)
def test_cantools_decodes_drive_frames_to_our_values(side, bus):
    cfg, db = _load(side, bus)
    drives = [d for d in cfg.drives() if d.bus == bus]
    for k, d in enumerate(drives):
        n = d.node_id
        sw, pos = co.statusword_of(co.State.OPERATION_ENABLED), -123456789 + k
        assert db.decode_message(co.COB_TPDO1 + n, co.TPDO1.pack(sw, pos)) == {"statusword": sw, "position_actual": pos}
        assert db.decode_message(co.COB_RPDO1 + n, co.RPDO1.pack(co.CW_ENABLE_OPERATION, -321)) == {
            "controlword": co.CW_ENABLE_OPERATION, "target_torque": -321}
        emcy = db.decode_message(co.COB_EMCY + n, co.pack_emcy(co.EMCY_HEARTBEAT, 0x11, bytes([1, 0, 0, 0, 0])))
        assert emcy == {"error_code": co.EMCY_HEARTBEAT, "error_register": 0x11, "manufacturer": 1}
        hb = db.decode_message(co.COB_HEARTBEAT + n, co.HEARTBEAT.pack(co.HB_OPERATIONAL), decode_choices=False)
        assert hb == {"nmt_state": co.HB_OPERATIONAL}
        sdo = db.decode_message(co.COB_SDO_REQUEST + n, co.pack_sdo_download(co.OD_RATED_TORQUE, 0, 400, 4))
        assert (sdo["index"], sdo["subindex"], sdo["data"]) == (co.OD_RATED_TORQUE, 0, 400)
    assert db.get_message_by_frame_id(co.COB_SYNC).length == 0
    nmt = db.decode_message(co.COB_NMT, co.NMT.pack(co.NMT_START, 3))
    assert nmt == {"command": co.NMT_START, "node": 3}


def test_cantools_decodes_jr3_frames_to_our_values():
    for side in ("slave", "master"):
        cfg = load_hardware_config(HW / f"{side}_can.toml")
        jr3 = cfg.jr3_device()
        db = cantools.database.load_file(HW / "dbc" / f"{side}_{jr3.bus}.dbc")
        counts = np.array([-16384, 16384, 7, -1, 0, 12345], dtype=np.int16)
        forces, moments = jc.pack_sample(counts, 65535)
        assert db.decode_message(jc.OP_FORCES | jr3.node_id, forces) == {"fx": -16384, "fy": 16384, "fz": 7,
                                                                         "frame_counter": 65535}
        assert db.decode_message(jc.OP_MOMENTS | jr3.node_id, moments) == {"mx": -1, "my": 0, "mz": 12345,
                                                                           "frame_counter": 65535}
        assert db.decode_message(jc.OP_START_SYNC | jr3.node_id, jc.pack_cutoff(500.0)) == {"cutoff": 50000}
        ack = db.decode_message(jc.OP_ACK | jr3.node_id, jc.pack_full_scales(0, 200, 200, 400))
        assert ack == {"state": 0, "full_scale_0": 200, "full_scale_1": 200, "full_scale_2": 400}


@pytest.mark.parametrize("side,bus", CASES)
def test_no_two_frames_of_a_bus_share_an_id(side, bus):
    _, db = _load(side, bus)
    ids = [m.frame_id for m in db.messages]
    assert len(ids) == len(set(ids))
