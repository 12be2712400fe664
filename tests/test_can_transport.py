"""The CAN transport against the simulated drives and JR3 bridge, in lockstep on python-can's `virtual` bus.

The robot behind the simulators is a test double (SimulatedRobotIO): encoder counts it is told, currents it
records. Each cycle: host read, host write, devices step (the devices answer the SYNC of this cycle, the host
reads the answer next cycle).
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
from pathlib import Path

import can
import numpy as np
import pytest

from teleop.drivers import cia402_codec as co
from teleop.drivers import jr3_codec as jc
from teleop.drivers.can_transport import CAN_ERR_BUSOFF, CAN_ERR_CRTL, CAN_ERR_CRTL_TX_PASSIVE, CanTransport
from teleop.drivers.hardware_config import FaultConfig, load_hardware_config
from teleop.drivers.transport import AMP_ENABLED, AMP_FAULT, AMP_WATCHDOG
from teleop.errors import HardwareError
from teleop.sim_hw.can_device_set import CanDeviceSet

CONFIG = Path(__file__).resolve().parents[1] / "config" / "hardware"
PERIOD_NS = 1_000_000
_run = itertools.count()


class RobotDouble:
    """SimulatedRobotIO: counts set by the test, currents recorded, a fixed JR3 sample."""

    def __init__(self, n: int):
        self.counts = np.arange(n, dtype=np.int64) * 1000 - 3000
        self.current_a = np.zeros(n)
        self.enabled = np.zeros(n, dtype=bool)
        self.jr3 = (np.array([100, -200, 300, -40, 50, -60], dtype=np.int16), 0, 0)

    def encoder_counts(self):
        return self.counts

    def apply(self, current_a, enabled):
        self.current_a[:] = current_a
        self.enabled[:] = enabled

    def jr3_sample(self):
        return self.jr3


def _channel(backend: str, side: str, tag: int, k: int, name: str) -> str:
    return f"vcan{k}" if backend == "socketcan" else f"{side}-{tag}-{name}"


class Rig:
    def __init__(self, side: str, faults=(), backend: str = "virtual"):
        cfg = load_hardware_config(CONFIG / f"{side}_can.toml")
        tag = next(_run)
        buses = tuple(dataclasses.replace(b, interface=backend, channel=_channel(backend, side, tag, k, b.name))
                      for k, b in enumerate(cfg.buses))
        self.backend = backend
        self.cfg = dataclasses.replace(cfg, buses=buses, faults=tuple(faults))
        self.io = RobotDouble(self.cfg.n_joints)
        self.t_ns = 0
        self.devices = CanDeviceSet(self.cfg, self.io)
        self.host = CanTransport(self.cfg, idle=self._idle)
        self.spy = {b.name: can.Bus(interface=backend, channel=b.channel) for b in buses}  # a third node

    def _idle(self):  # set-up answers come within 10 us of simulated time, before any fault's at_s
        self.t_ns += 10_000
        self.devices.step(self.t_ns)

    def cycle(self, enable=True, current_a=None):
        self.t_ns += PERIOD_NS
        s = self.host.read(self.t_ns, PERIOD_NS)
        cur = np.zeros(self.cfg.n_joints) if current_a is None else current_a
        self.host.write(self.t_ns, PERIOD_NS, enable, cur)
        self.devices.step(self.t_ns)
        return copy.deepcopy(s)  # the transport reuses its sample from read to read

    def run(self, cycles, **kw):
        return [self.cycle(**kw) for _ in range(cycles)]

    def close(self):
        self.host.close()
        self.devices.close()
        for b in self.spy.values():
            b.shutdown()


def _vcan_missing() -> str | None:
    missing = [f"vcan{i}" for i in range(5) if not Path(f"/sys/class/net/vcan{i}").exists()]
    return f"no {', '.join(missing)} on this machine (create them with scripts/vcan-up.sh)" if missing else None


_NO_VCAN = pytest.mark.skipif(_vcan_missing() is not None, reason=str(_vcan_missing()))


@pytest.fixture(params=[pytest.param((side, backend), id=f"{side}-{backend}",
                                     marks=[_NO_VCAN] if backend == "socketcan" else [])
                        for side in ("slave", "master") for backend in ("virtual", "teleop_ipc", "socketcan")])
def rig(request, tmp_path, monkeypatch):
    monkeypatch.setenv("TELEOP_CAN_IPC_DIR", str(tmp_path))
    side, backend = request.param
    r = Rig(side, backend=backend)
    r.host.configure()
    yield r
    r.close()


def _faults(samples):
    return [f for s in samples for f in s.faults]


def test_configure_reads_the_full_scales_from_the_bridge(rig):
    assert rig.host.jr3_full_scales.tolist() == list(rig.cfg.jr3.full_scale_force_n) + list(rig.cfg.jr3.full_scale_moment_dnm)


def test_drives_come_up_one_step_per_cycle_and_follow_the_current(rig):
    n = rig.cfg.n_joints
    current = np.linspace(-0.8, 0.8, n)
    rig.host.activate()
    samples = rig.run(6, current_a=current)
    assert all(s.amp_status[0] & AMP_ENABLED == 0 for s in samples[:3])  # SOD -> RTSO -> SO -> OE: 3 steps
    last = samples[-1]
    assert np.all(last.amp_status == AMP_ENABLED) and np.all(last.joints_fresh)
    assert last.counts.tolist() == rig.io.counts.tolist()
    assert rig.io.enabled.all()
    # per mille of the rated torque: within half a per mille of it
    for d, i_cmd, i_got in zip(rig.host.drives, current, rig.io.current_a):
        assert abs(i_got - i_cmd) <= 0.5 / d.permille_per_amp + 1e-12
    assert _faults(samples) == []
    rig.host.deactivate()
    s = rig.run(2, current_a=current)[-1]
    assert not rig.io.enabled.any() and np.all(s.amp_status & AMP_ENABLED == 0)


def test_the_jr3_sample_arrives_paired_with_its_frame_counter(rig):
    samples = rig.run(4)
    s = samples[-1]
    assert s.jr3_fresh and s.jr3_counts.tolist() == rig.io.jr3[0].tolist() and s.jr3_error_word == 0
    counters = [x.jr3_frame_counter for x in samples[1:]]
    assert all(b > a for a, b in zip(counters, counters[1:]))  # the sensor's frames, ~7.8 per cycle


def test_zero_makes_the_next_sample_read_zero(rig):
    rig.run(2)
    rig.host.zero_jr3()
    s = rig.run(3)[-1]
    assert s.jr3_fresh and s.jr3_counts.tolist() == [0] * 6


def test_a_saturated_axis_is_reported_in_the_error_word(rig):
    rig.io.jr3 = (np.array([16384, 0, 0, 0, 0, -16384], dtype=np.int16), 0,
                  jc.ERROR_SATURATED_AXIS[0] | jc.ERROR_SATURATED_AXIS[5])
    s = rig.run(3)[-1]
    assert s.jr3_error_word == jc.ERROR_SATURATED_AXIS[0] | jc.ERROR_SATURATED_AXIS[5]


def _inject(rig, bus, can_id, data, **kw):
    rig.spy[bus].send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False, **kw))


def test_bad_frames_are_dropped_and_counted_never_raised_and_never_move_a_joint(rig):
    rig.run(3)
    before = rig.cycle()
    counts = before.counts.copy()
    d0 = rig.cfg.drives()[0]
    jr3 = rig.cfg.jr3_device()
    _inject(rig, d0.bus, co.COB_TPDO1 + d0.node_id, b"\x37\x02\x00")  # short TPDO
    _inject(rig, d0.bus, co.COB_TPDO1 + d0.node_id, bytes(8))  # long TPDO
    _inject(rig, d0.bus, 0x123, b"\x01")  # nobody's id
    _inject(rig, d0.bus, co.COB_TPDO1 + d0.node_id, b"", is_remote_frame=True)
    _inject(rig, jr3.bus, jc.OP_FORCES | jr3.node_id, b"\x01\x02")
    before_counters = dict(before.counters)
    s = rig.host.read(rig.t_ns + 1, PERIOD_NS)
    assert s.counters["bad_length"] - before_counters["bad_length"] == 3
    assert s.counters["unknown_id"] - before_counters["unknown_id"] == 1
    assert s.counters["remote_frame"] - before_counters["remote_frame"] == 1
    assert s.counts.tolist() == counts.tolist() and s.faults == []


def test_a_stale_or_unpaired_jr3_half_is_dropped(rig):
    rig.run(3)
    jr3 = rig.cfg.jr3_device()
    last = rig.cycle().jr3_frame_counter
    forces, moments = jc.pack_sample(np.array([9, 9, 9, 9, 9, 9], dtype=np.int16), last)  # not newer
    _inject(rig, jr3.bus, jc.OP_FORCES | jr3.node_id, forces)
    _inject(rig, jr3.bus, jc.OP_MOMENTS | jr3.node_id, moments)
    f2, _ = jc.pack_sample(np.zeros(6, dtype=np.int16), last + 3)
    _ , m2 = jc.pack_sample(np.zeros(6, dtype=np.int16), last + 4)
    _inject(rig, jr3.bus, jc.OP_FORCES | jr3.node_id, f2)
    _inject(rig, jr3.bus, jc.OP_MOMENTS | jr3.node_id, m2)
    s = rig.host.read(rig.t_ns + 1, PERIOD_NS)
    assert s.counters["jr3_stale"] == 1 and s.counters["jr3_unpaired"] == 1
    assert s.jr3_counts.tolist() == rig.io.jr3[0].tolist()  # the bridge's own sample, neither injected one


@pytest.mark.parametrize("error_id,data,counter", [(CAN_ERR_BUSOFF, bytes(8), "bus_off"),
                                                   (CAN_ERR_CRTL, bytes([0, CAN_ERR_CRTL_TX_PASSIVE]) + bytes(6),
                                                    "bus_error_passive")])
def test_bus_off_and_error_passive_are_counted_and_a_fault_of_the_bus(rig, error_id, data, counter):
    if rig.backend == "socketcan":
        pytest.skip("on SocketCAN the kernel makes error frames: no node can send one")
    rig.run(2)
    bus = rig.cfg.buses[0].name
    rig.spy[bus].send(can.Message(arbitration_id=error_id, data=data, is_error_frame=True, is_extended_id=False))
    s = rig.host.read(rig.t_ns + 1, PERIOD_NS)
    assert s.counters[counter] == 1 and s.counters["error_frames"] == 1
    assert [(f.device, counter.replace("bus_", "").replace("_", " ") in f.reason) for f in s.faults] == [(f"bus {bus}", True)]


def _fault_rig(side, fault):
    r = Rig(side, faults=(fault,))
    r.host.configure()
    r.host.activate()
    return r


def test_an_amplifier_fault_comes_as_emcy_and_fault_bits_and_a_reset_recovers():
    joint = "elbow"
    r = _fault_rig("slave", FaultConfig(kind="amplifier_fault", at_s=0.02, target=joint))
    try:
        k = [j.name for j in r.cfg.joints].index(joint)
        name = [d.name for d in r.cfg.drives() if d.joint == joint][0]
        samples = r.run(40)
        faults = _faults(samples)
        assert any(f.device == name and "EMCY 0x5000" in f.reason for f in faults)
        assert samples[-1].amp_status[k] & AMP_FAULT and not r.io.enabled[k]
        assert all(f.device == name for f in faults)
        r.host.deactivate()
        r.run(2)
        r.devices.faults = type(r.devices.faults)(())  # the cause is gone
        r.host.activate()
        s = r.run(8)[-1]
        assert s.amp_status[k] == AMP_ENABLED
    finally:
        r.close()


def test_a_drive_whose_heartbeat_stops_is_reported_lost():
    r = _fault_rig("slave", FaultConfig(kind="heartbeat_loss", at_s=0.05, target="drive_wrist_1"))
    try:
        faults = _faults(r.run(300))
        assert [f for f in faults if "heartbeat lost" in f.reason][0].device == "drive_wrist_1"
    finally:
        r.close()


def test_a_lost_heartbeat_is_reported_in_the_first_read_past_the_consumer_time_and_only_then():
    r = _fault_rig("slave", FaultConfig(kind="heartbeat_loss", at_s=0.05, target="drive_wrist_1"))
    try:
        reported = set()
        for _ in range(300):
            s = r.cycle()
            for d in r.host.drives:
                lost = [f.reason for f in s.faults if f.device == d.name and "heartbeat lost" in f.reason]
                silent_ns = r.t_ns - d.last_heartbeat_ns
                if silent_ns > d.consumer_ns and d.name not in reported:
                    assert lost == [f"heartbeat lost: none for {silent_ns / 1e6:.0f} ms (producer {d.heartbeat_ms} ms)"]
                    reported.add(d.name)
                else:
                    assert lost == []
        assert reported == {"drive_wrist_1"}
    finally:
        r.close()


def test_a_silent_host_faults_every_drive_by_its_heartbeat_consumer():
    r = Rig("slave")
    try:
        r.host.configure()
        r.host.activate()
        r.run(30)
        assert r.io.enabled.all()
        for _ in range(r.cfg.host_heartbeat_timeout_ms + 20):  # the host process hangs: no frames at all
            r.t_ns += PERIOD_NS
            r.devices.step(r.t_ns)
        assert not r.io.enabled.any()
        s = r.cycle()
        assert np.all(s.amp_status & AMP_FAULT) and np.all(s.amp_status & AMP_WATCHDOG)
        assert {f.device for f in s.faults} == {d.name for d in r.cfg.drives()}
    finally:
        r.close()


@pytest.mark.parametrize("kind", ["bus_silence", "frame_loss"])
def test_a_silent_or_lossy_bus_leaves_its_joints_stale_and_their_heartbeats_lost(kind):
    bus = "can1"
    r = _fault_rig("slave", FaultConfig(kind=kind, at_s=0.01, target=bus, rate=1.0 if kind == "frame_loss" else None))
    try:
        samples = r.run(200)
        on_bus = [i for i, d in enumerate(r.cfg.drives()) if d.bus == bus]
        assert not samples[-1].joints_fresh[on_bus].any() and samples[-1].joints_fresh[[0]].all()
        lost = {f.device for f in _faults(samples) if "heartbeat lost" in f.reason}
        assert lost == {r.cfg.drives()[i].name for i in on_bus}
    finally:
        r.close()


def test_configure_names_the_device_that_does_not_answer():
    r = Rig("slave")
    try:
        r.host._idle = lambda: None  # nobody steps the simulators: every request goes unanswered
        with pytest.raises(HardwareError, match=r"drive_shoulder_1: SDO read 0x1000:0: no answer"):
            r.host.configure()
        r.host.close()
    finally:
        r.close()


def test_random_garbage_on_every_bus_is_dropped_and_counted_and_moves_nothing(rig):
    rig.host.activate()
    rig.run(6)
    before = rig.cycle()
    ours = set()
    for d in rig.cfg.drives():
        ours |= {co.COB_TPDO1 + d.node_id, co.COB_EMCY + d.node_id, co.COB_HEARTBEAT + d.node_id}
    jr3 = rig.cfg.jr3_device()
    ours |= {jc.OP_FORCES | jr3.node_id, jc.OP_MOMENTS | jr3.node_id, jc.OP_BOOTUP | jr3.node_id, jc.OP_ACK | jr3.node_id}
    rng = np.random.default_rng(7)
    sent = 0
    for _ in range(300):
        cid = int(rng.integers(0, 0x800))
        if cid in ours or cid == co.COB_SYNC:
            cid = 0x7EE  # an id nobody here uses
        data = bytes(rng.integers(0, 256, size=int(rng.integers(0, 9)), dtype=np.uint8))
        _inject(rig, rig.cfg.buses[sent % len(rig.cfg.buses)].name, cid, data)
        sent += 1
    for d in rig.cfg.drives()[:2]:  # our ids with lengths no frame of ours has
        _inject(rig, d.bus, co.COB_TPDO1 + d.node_id, bytes(7))
        sent += 1
    s = rig.host.read(rig.t_ns + 1, PERIOD_NS)
    assert s.counts.tolist() == before.counts.tolist() and s.amp_status.tolist() == before.amp_status.tolist()
    dropped = sum(s.counters[k] - before.counters[k] for k in ("unknown_id", "bad_length"))
    assert dropped == sent and s.faults == []


def test_configure_sets_each_drive_up_by_sdo_and_starts_it(rig):
    for (bus, sim, _, joint, name), d in zip(rig.devices.drives, rig.cfg.drives()):
        od = {k: v[0] for k, v in sim.od.items()}
        assert od[(co.OD_MODES_OF_OPERATION, 0)] == co.MODE_CYCLIC_SYNC_TORQUE
        assert od[(co.OD_RATED_TORQUE, 0)] == round(d.rated_torque_nm * 1000)
        assert od[(co.OD_HEARTBEAT_PRODUCER, 0)] == d.heartbeat_ms
        assert od[(co.OD_HEARTBEAT_CONSUMER, 1)] == co.HOST_NODE_ID << 16 | rig.cfg.host_heartbeat_timeout_ms
        assert od[(co.OD_TPDO1_COMM, 1)] == co.COB_TPDO1 + d.node_id  # enabled again after its mapping
        assert od[(co.OD_RPDO1_COMM, 2)] == co.PDO_TRANSMISSION_SYNC
        assert sim.nmt == co.HB_OPERATIONAL


def test_a_controller_that_reports_error_passive_then_bus_off_is_counted_once_each_and_faults_the_bus(tmp_path,
                                                                                                  monkeypatch):
    from teleop.drivers.can_ipc_bus import IpcCanBus

    monkeypatch.setenv("TELEOP_CAN_IPC_DIR", str(tmp_path))

    class ReportingBus(IpcCanBus):  # an interface whose controller reports its error state
        reported = can.BusState.ACTIVE

        @property
        def state(self):
            return self.reported

    r = Rig("slave", backend="teleop_ipc")
    try:
        r.host._bus_factory = lambda b: ReportingBus(b.channel)
        r.host.configure()
        r.run(2)
        bus = r.host.buses["can1"]
        bus.reported = can.BusState.PASSIVE
        s1 = r.cycle()
        s2 = r.cycle()
        bus.reported = can.BusState.ERROR
        s3 = r.cycle()
        assert (s1.counters["bus_error_passive"], s2.counters["bus_error_passive"]) == (1, 1)
        assert s3.counters["bus_off"] == 1
        assert [(f.device, f.reason) for f in s1.faults] == [("bus can1", "error passive (controller state)")]
    finally:
        r.close()


def test_a_drive_that_leaves_operational_is_reported_once_not_at_every_heartbeat():
    r = Rig("slave")
    try:
        r.host.configure()
        r.run(5)
        d = r.cfg.drives()[0]
        _inject(r, d.bus, co.COB_NMT, co.NMT.pack(co.NMT_PRE_OPERATIONAL, d.node_id))  # someone else's NMT
        faults = _faults(r.run(3 * d.heartbeat_ms))
        assert [f.reason for f in faults if f.device == d.name] == ["heartbeat reports NMT state 0x7f, not OPERATIONAL"]
    finally:
        r.close()


@pytest.mark.parametrize("held_mnm,ok", [(None, True), (123, False)])
def test_a_read_only_rated_torque_must_match_the_config(held_mnm, ok):
    r = Rig("slave")
    try:
        _, sim, *_ = r.devices.drives[0]
        entry = sim.od[(co.OD_RATED_TORQUE, 0)]
        entry[0] = round(r.cfg.drives()[0].rated_torque_nm * 1000) if held_mnm is None else held_mnm
        entry[3] = False  # read-only in this drive
        if ok:
            r.host.configure()
        else:
            with pytest.raises(HardwareError, match=r"drive_shoulder_1: rated torque 0x6076 is 123 mN m .*rated_torque_nm"):
                r.host.configure()
    finally:
        r.close()


def test_the_host_cycle_is_complete_with_the_sync_of_the_last_bus_the_host_writes(rig):
    """sim-hw steps its plant after the host's cycle (teleop/sim_hw/plant_phase_lock.py): only once the SYNC of
    the last bus came, so that every bus's RPDOs are in (the host writes the buses one after the other); a SYNC
    lost on another bus, or two cycles drained at once, does not move that point."""
    rig.run(5)
    done = rig.devices.host_cycle_ns
    assert done is not None
    names = [b.name for b in rig.cfg.buses]
    assert len(names) >= 3
    host_side = {name: can.Bus(interface=rig.backend, channel=b.channel) for name, b in zip(names, rig.cfg.buses)}
    try:
        for k, name in enumerate(names):
            host_side[name].send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
            rig.devices.step(done + (k + 1) * 1000)
            expected = done if k < len(names) - 1 else done + len(names) * 1000
            assert rig.devices.host_cycle_ns == expected, (k, name)
        t = rig.devices.host_cycle_ns
        for name in names[1:]:  # a cycle whose first bus lost its SYNC: the last bus still completes it
            host_side[name].send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        rig.devices.step(t + 10_000)
        assert rig.devices.host_cycle_ns == t + 10_000
        for _ in range(2):  # two cycles drained in one step: complete at the last one
            for name in names:
                host_side[name].send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        rig.devices.step(t + 20_000)
        assert rig.devices.host_cycle_ns == t + 20_000
        host_side[names[0]].send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        rig.devices.step(t + 30_000)  # the first bus's SYNC alone completes nothing
        assert rig.devices.host_cycle_ns == t + 20_000
    finally:
        for bus in host_side.values():
            bus.shutdown()
