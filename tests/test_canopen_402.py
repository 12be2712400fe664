"""An independent CANopen client, the canopen package's BaseNode402, drives our drive simulator across
processes: SDO reads of the PDO configuration, NMT, SYNC-driven TPDOs, and the CiA 402 state machine to
OPERATION ENABLED and back."""

from __future__ import annotations

import subprocess
import sys
import uuid
from pathlib import Path

import canopen
import pytest
from canopen.objectdictionary import ODRecord, ODVariable, ObjectDictionary
from canopen.objectdictionary import datatypes as dt

from teleop.drivers import cia402_codec as co

NODE = 5
SERVER = Path(__file__).with_name("drive_server.py")


def _var(index, sub, name, data_type, access="rw"):
    v = ODVariable(name, index, sub)
    v.data_type = data_type
    v.access_type = access
    return v


def _record(index, name, members):
    r = ODRecord(name, index)
    r.add_member(_var(index, 0, "count", dt.UNSIGNED8, "ro"))
    for sub, (n, t) in members.items():
        r.add_member(_var(index, sub, n, t))
    return r


def drive_dictionary() -> ObjectDictionary:
    """The client's view of the drive's object dictionary (what an EDS file would give it)."""
    od = ObjectDictionary()
    od.add_object(_var(co.OD_DEVICE_TYPE, 0, "device type", dt.UNSIGNED32, "ro"))
    od.add_object(_var(co.OD_CONTROLWORD, 0, "controlword", dt.UNSIGNED16))
    od.add_object(_var(co.OD_STATUSWORD, 0, "statusword", dt.UNSIGNED16, "ro"))
    od.add_object(_var(co.OD_MODES_OF_OPERATION, 0, "modes of operation", dt.INTEGER8))
    od.add_object(_var(co.OD_MODES_DISPLAY, 0, "modes of operation display", dt.INTEGER8, "ro"))
    od.add_object(_var(co.OD_POSITION_ACTUAL, 0, "position actual", dt.INTEGER32, "ro"))
    od.add_object(_var(co.OD_TARGET_TORQUE, 0, "target torque", dt.INTEGER16))
    comm = {1: ("cob id", dt.UNSIGNED32), 2: ("transmission type", dt.UNSIGNED8)}
    od.add_object(_record(co.OD_RPDO1_COMM, "RPDO1 communication", comm))
    od.add_object(_record(co.OD_RPDO1_MAP, "RPDO1 mapping", {1: ("entry 1", dt.UNSIGNED32), 2: ("entry 2", dt.UNSIGNED32)}))
    od.add_object(_record(co.OD_TPDO1_COMM, "TPDO1 communication", {**comm, 3: ("inhibit", dt.UNSIGNED16),
                                                                      5: ("event timer", dt.UNSIGNED16)}))
    od.add_object(_record(co.OD_TPDO1_MAP, "TPDO1 mapping", {1: ("entry 1", dt.UNSIGNED32), 2: ("entry 2", dt.UNSIGNED32)}))
    return od


@pytest.fixture
def drive_channel(tmp_path, monkeypatch):
    monkeypatch.setenv("TELEOP_CAN_IPC_DIR", str(tmp_path))
    channel = f"co-{uuid.uuid4().hex[:8]}"
    server = subprocess.Popen([sys.executable, str(SERVER), channel, str(NODE)], stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout.readline().strip() == "ready"
        yield channel
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


def test_canopen_base_node_402_brings_the_drive_to_operation_enabled_and_back(drive_channel):
    network = canopen.Network()
    network.connect(interface="teleop_ipc", channel=drive_channel)
    node = canopen.BaseNode402(NODE, drive_dictionary())
    # canopen's own waits (0.8 s per state change) are for a quiet machine; this one is shared and loaded
    node.TIMEOUT_SWITCH_STATE_FINAL, node.TIMEOUT_SWITCH_STATE_SINGLE, node.TIMEOUT_CHECK_TPDO = 10.0, 5.0, 2.0
    try:
        network.add_node(node)
        assert node.sdo[co.OD_DEVICE_TYPE].raw & 0xFFFF == 402
        node.nmt.state = "PRE-OPERATIONAL"
        node.setup_402_state_machine()  # reads both PDOs' configuration by SDO
        assert node.tpdo[1].cob_id == co.COB_TPDO1 + NODE and node.tpdo[1].enabled
        assert [v.index for v in node.tpdo[1]] == [co.OD_STATUSWORD, co.OD_POSITION_ACTUAL]
        assert [v.index for v in node.rpdo[1]] == [co.OD_CONTROLWORD, co.OD_TARGET_TORQUE]
        node.sdo[co.OD_MODES_OF_OPERATION].raw = co.MODE_CYCLIC_SYNC_TORQUE
        assert node.sdo[co.OD_MODES_DISPLAY].raw == co.MODE_CYCLIC_SYNC_TORQUE
        node.nmt.state = "OPERATIONAL"
        network.sync.start(0.005)
        node.rpdo[1].start(0.005)  # a synchronous RPDO is the client's to send every cycle
        node.tpdo[1].wait_for_reception(timeout=5)
        assert node.state == "SWITCH ON DISABLED"
        node.state = "OPERATION ENABLED"
        assert node.state == "OPERATION ENABLED"
        node.state = "SWITCH ON DISABLED"
        assert node.state == "SWITCH ON DISABLED"
    finally:
        for pdo in node.rpdo.map.values():
            pdo.stop()
        network.sync.stop()
        network.disconnect()


def test_the_drive_refuses_what_it_does_not_have_with_the_standard_abort_codes(drive_channel):
    network = canopen.Network()
    network.connect(interface="teleop_ipc", channel=drive_channel)
    try:
        node = network.add_node(NODE, drive_dictionary())
        with pytest.raises(canopen.SdoAbortedError) as read_only:
            node.sdo.download(co.OD_STATUSWORD, 0, b"\x00\x00")
        assert read_only.value.code == co.SDO_ABORT_READ_ONLY
        with pytest.raises(canopen.SdoAbortedError) as missing:
            node.sdo.upload(0x2000, 0)
        assert missing.value.code == co.SDO_ABORT_NO_OBJECT
        with pytest.raises(canopen.SdoAbortedError) as bad_mode:
            node.sdo[co.OD_MODES_OF_OPERATION].raw = 1  # profile position: not this drive's
        assert bad_mode.value.code == co.SDO_ABORT_VALUE_RANGE
    finally:
        network.disconnect()


def test_canopen_reads_the_drives_name_and_versions_by_segmented_upload(drive_channel):
    """The canopen package's own SDO client, across processes: 0x1008 and 0x100A are longer than 4 bytes, so the
    drive answers them segmented; 0x1009 (3 bytes) expedited."""
    from teleop.sim_hw.cia402_drive_sim import DEVICE_NAME, HARDWARE_VERSION, SOFTWARE_VERSION

    network = canopen.Network()
    network.connect(interface="teleop_ipc", channel=drive_channel)
    try:
        node = network.add_node(NODE, drive_dictionary())
        assert node.sdo.upload(co.OD_DEVICE_NAME, 0) == DEVICE_NAME
        assert node.sdo.upload(co.OD_SOFTWARE_VERSION, 0) == SOFTWARE_VERSION
        assert node.sdo.upload(co.OD_HARDWARE_VERSION, 0) == HARDWARE_VERSION
        assert len(DEVICE_NAME) > 4 * 7  # several segments, the toggle alternating
    finally:
        network.disconnect()
