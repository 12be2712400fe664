"""The camera head's CSP drives: set-up (mode 8, RPDO1 = controlword + target position), enabling without a
motion, following targets, bad frames and bad targets counted or refused without a motion, a silent drive
as a fault; and the camera head's config checks. Host driver and drive simulator over python-can's virtual
bus, each speaking cia402_codec."""

from __future__ import annotations

import dataclasses
import itertools
import tomllib

import can
import numpy as np
import pytest

from teleop.drivers import cia402_codec as co
from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.drivers.camera_head_drives import CameraHeadDrives
from teleop.drivers.hardware_config import load_hardware_config
from teleop.errors import ConfigError
from teleop.schema import build
from teleop.sim_hw.camera_head_sim import CameraHeadSim

from conftest import ROOT

PERIOD_NS = 1_000_000
_channels = itertools.count()


class Rig:
    """Host and simulated head on one virtual channel, on a virtual clock."""

    def __init__(self, q0=(0.0, 0.0, 0.0), **cfg):
        self.cfg = CameraHeadConfig(interface="virtual", channel=f"test-camera-head-{next(_channels)}", **cfg)
        self.sim = CameraHeadSim(self.cfg, PERIOD_NS, q0)
        self.host = CameraHeadDrives(self.cfg, PERIOD_NS)
        self.t_ns = 0

    def idle(self):
        self.t_ns += PERIOD_NS
        self.sim.step(self.t_ns)

    def cycle(self, target=None):
        self.t_ns += PERIOD_NS
        reading = self.host.read(self.t_ns)
        self.host.write(self.t_ns, reading.q_rad if target is None else target)
        self.sim.step(self.t_ns)
        return reading

    def close(self):
        self.host.close()
        self.sim.close()


@pytest.fixture
def rig():
    r = Rig(q0=np.radians([10.0, -5.0, 3.0]))
    r.host.configure(r.idle)
    yield r
    r.close()


def test_csp_rpdo_round_trip():
    for cw, target in ((co.CW_ENABLE_OPERATION, 0), (co.CW_SHUTDOWN, -2**31), (0x80, 2**31 - 1)):
        data = co.RPDO1_CSP.pack(cw, target)
        assert len(data) == 6 and co.RPDO1_CSP.unpack(data) == (cw, target)


def test_setup_puts_every_drive_in_cyclic_synchronous_position(rig):
    rig.cycle()  # the drives take the NMT START of the set-up's end
    for d in rig.sim.drives:
        assert d.mode == co.MODE_CYCLIC_SYNC_POSITION
        assert d.position_mapped
        assert d.od[(co.OD_RPDO1_MAP, 2)][0] == co.MAP_TARGET_POSITION
        assert d.od[(co.OD_TPDO1_MAP, 2)][0] == co.MAP_POSITION_ACTUAL
        assert d.nmt == co.HB_OPERATIONAL


def test_enabling_does_not_move_the_head_then_it_follows(rig):
    start = rig.sim.q_rad
    rig.host.activate()
    for _ in range(40):  # the state machine, one step per head cycle; the host sends the actual position
        reading = rig.cycle()
    assert reading.enabled and not reading.fault
    np.testing.assert_allclose(rig.sim.q_rad, start, atol=np.radians(0.5))  # only the servo's own settling
    goal = np.radians([40.0, 20.0, -10.0])
    for _ in range(600):
        reading = rig.cycle(goal)
    np.testing.assert_allclose(reading.q_rad, goal, atol=np.radians(0.2))
    np.testing.assert_allclose(rig.sim.q_rad, goal, atol=np.radians(0.2))
    assert rig.host.counters["bad_length"] == 0 and rig.host.counters["head_cycles"] == 320


def test_bad_frames_are_counted_and_move_nothing(rig):
    rig.host.activate()
    for _ in range(40):
        rig.cycle()
    held = rig.sim.q_rad
    intruder = can.Bus(interface="virtual", channel=rig.cfg.channel)
    try:
        for _ in range(50):
            # a TPDO of the wrong length, a frame of no drive of ours, a wild position actual of the wrong size
            intruder.send(can.Message(arbitration_id=co.COB_TPDO1 + rig.cfg.node_id[0], data=b"\x27\x06\x00",
                                      is_extended_id=False))
            intruder.send(can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False))
            reading = rig.cycle(held)
    finally:
        intruder.shutdown()
    assert rig.host.counters["bad_length"] == 50 and rig.host.counters["unknown_id"] >= 50
    assert reading.enabled and not reading.fault
    np.testing.assert_allclose(rig.sim.q_rad, held, atol=np.radians(0.05))


def test_a_non_finite_target_is_never_sent(rig):
    rig.host.activate()
    for _ in range(40):
        rig.cycle()
    held = rig.sim.q_rad
    for bad in (np.array([np.nan, np.nan, np.nan]), np.array([np.inf, -np.inf, 1e300])):
        for _ in range(20):
            rig.cycle(bad)
    np.testing.assert_allclose(rig.sim.q_rad, held, atol=np.radians(0.05))
    assert rig.host.counters["bad_targets"] == 3 * 20  # 40 cycles, a head cycle every 2nd


def test_a_silent_drive_is_a_fault_and_the_head_is_disabled(rig):
    rig.host.activate()
    for _ in range(40):
        rig.cycle()
    silent = rig.sim.drives[1]
    silent.sync = lambda t_ns, counts: None  # the tilt drive stops answering SYNC (its heartbeat goes on)
    for _ in range(rig.cfg.position_timeout_ms + 5):
        reading = rig.cycle()
    assert "camera_tilt" in reading.fault and "no position" in reading.fault
    assert not reading.enabled
    for _ in range(10):
        rig.cycle()
    assert not any(d.enabled for d in rig.sim.drives if d is not silent)  # the host disabled them


def _head_table(**over):
    return {"interface": "socketcan", "channel": "can9", **over}


def test_camera_head_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="node_id"):
        build(CameraHeadConfig, _head_table(node_id=[1, 1, 2]), "x.toml", "hardware.camera_head")
    with pytest.raises(ConfigError, match="limits: tilt"):
        build(CameraHeadConfig, _head_table(limits={"lower_deg": [-170.0, -80.0, -30.0]}), "x.toml",
              "hardware.camera_head")
    with pytest.raises(ConfigError, match="cycle_divider"):
        build(CameraHeadConfig, _head_table(cycle_divider=0), "x.toml", "hardware.camera_head")


def _slave_can():
    path = ROOT / "config" / "hardware" / "slave_can.toml"
    return path, tomllib.loads(path.read_text())


def test_the_camera_head_has_a_bus_of_its_own_within_the_load_limit():
    path, doc = _slave_can()
    cfg = load_hardware_config(path)
    assert cfg.camera_head is not None and cfg.camera_head.bus_load_worst(cfg.period_ns) < 0.70
    doc["hardware"]["camera_head"]["channel"] = "can1"
    with pytest.raises(ConfigError, match="camera_head.channel = 'can1': bus 'can1' is on it"):
        load_hardware_config(path, doc)
    _, doc = _slave_can()
    doc["hardware"]["camera_head"]["cycle_divider"] = 1  # 3 CSP drives at 1 kHz: 75 % of the bus
    with pytest.raises(ConfigError, match=r"camera_head.cycle_divider = 1: its bus would carry 75.0 %"):
        load_hardware_config(path, doc)


def test_the_camera_head_belongs_to_the_slave():
    path = ROOT / "config" / "hardware" / "master_io_board.toml"
    doc = tomllib.loads(path.read_text())
    doc["hardware"]["camera_head"] = _head_table()
    with pytest.raises(ConfigError, match="camera_head: the camera head is a device of the slave side"):
        load_hardware_config(path, doc)


def test_cst_drives_are_unchanged_by_the_csp_mode():
    d = CameraHeadDrives(dataclasses.replace(CameraHeadConfig(interface="virtual", channel="unused")), PERIOD_NS)
    assert all(x.mode == co.MODE_CYCLIC_SYNC_POSITION for x in d.drives)
    from teleop.drivers.cia402_drive import Cia402Drive

    with pytest.raises(ValueError, match="mode 9"):
        Cia402Drive("x", 1, 1.0, 0.1, 50, mode=9)
    assert Cia402Drive("x", 1, 1.0, 0.1, 50).mode == co.MODE_CYCLIC_SYNC_TORQUE


def test_a_drive_that_never_answers_is_a_fault():
    r = Rig()
    try:
        r.host.configure(r.idle)
        r.host.activate()
        r.sim.drives[2].sync = lambda t_ns, counts: None  # the roll drive never sends a TPDO
        for _ in range(r.cfg.position_timeout_ms + 5):
            reading = r.cycle()
        assert reading.fault.startswith("camera_roll: no position") and not reading.enabled
    finally:
        r.close()
