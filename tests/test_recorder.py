"""The recorder process: every pushed cycle on every channel (records == cycles), the black box at a fault,
a full ring drops and counts instead of blocking. Real processes, real shared memory, files read back from their
own schemas."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from teleop.controllers.telemetry_schema import TelemetryChannel, TelemetryField, TelemetrySchema, quantised
from teleop.rt.record_reader import read_records
from teleop.rt.record_ring import RecordRing
from teleop.rt.recorder import BLACKBOX_TOPIC, Recorder

SCHEMA = TelemetrySchema("master", (
    TelemetryChannel("/master/joint_state", "teleop.test.JointState", (
        TelemetryField("q_rad", "float64", (10,), "rad"), TelemetryField("current_a", "float32", (10,), "A"))),
    TelemetryChannel("/loop/timing", "teleop.test.LoopTiming", (
        TelemetryField("lateness_ns", "int64", (), "ns"), TelemetryField("overrun", "bool"))),
    TelemetryChannel("/node/state", "teleop.test.NodeState", (TelemetryField("state", "uint8"),)),
))
PERIOD_NS = 1_000_000


def record_of(k: int) -> np.ndarray:
    """Cycle k's record: every value a function of k, so that any mix-up shows."""
    r = SCHEMA.new_record()
    r["cycle"], r["t_ns"] = k, 5 * 10**9 + k * PERIOD_NS
    r["/master/joint_state:q_rad"] = np.sin(k + np.arange(10))
    r["/master/joint_state:current_a"] = np.arange(10) * 0.25 + k
    r["/loop/timing:lateness_ns"] = (k * 7919) % 100_000
    r["/loop/timing:overrun"] = k % 13 == 0
    r["/node/state:state"] = k % 5
    return r


def decoded(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        out: dict[str, list] = {}
        for _, channel, message, body in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message, body))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    return out, meta


def check_cycles(by_topic, cycles):
    """Every channel holds exactly `cycles`, each with the values record_of gave it."""
    for ch in SCHEMA.channels:
        got = sorted(by_topic[ch.topic], key=lambda mb: mb[0].sequence)
        assert [m.sequence for m, _ in got] == list(cycles), ch.topic
        for message, body in got[:: max(1, len(got) // 50)]:
            k = message.sequence
            want = record_of(k)
            assert message.log_time == want["t_ns"] and body.cycle == k
            assert (body.timestamp.seconds, body.timestamp.nanos) == divmod(int(want["t_ns"]), 10**9)
            for f in ch.fields:
                value = getattr(body, f.name)
                expected = want[f"{ch.topic}:{f.name}"]
                if f.dtype.startswith("float"):  # to the unit's step (test_recording_size checks the bound)
                    expected = quantised(expected, f.step)
                assert (list(value) if f.shape else value) == expected.tolist(), (ch.topic, f.name, k)


def test_after_a_normal_run_records_equal_cycles_and_every_value_is_there(tmp_path):
    n = 3000
    with Recorder(SCHEMA, tmp_path / "master.mcap") as recorder:
        assert all(recorder.push(record_of(k)) for k in range(n))
    stats = recorder.stats
    assert (stats.records, stats.cycles, stats.dropped, stats.black_boxes) == (n, n, 0, ())
    by_topic, meta = decoded(tmp_path / "master.mcap")
    check_cycles(by_topic, range(n))
    assert meta["/recorder"] == {"records": str(n), "cycles": str(n), "dropped": "0",
                                 "backlog_max": str(stats.backlog_max), "ring_cycles": "4096"}
    assert stats.loss_reason == "" and 1 <= stats.backlog_max <= n
    units = json.loads(meta["/telemetry"]["fields"])
    assert units["/master/joint_state:current_a"] == {"dtype": "float32", "shape": [10], "unit": "A", "doc": "",
                                                      "step": 2.0 ** -9}
    assert not list(tmp_path.glob("*.part"))


def test_a_fault_writes_the_last_cycles_with_the_reason(tmp_path):
    n, fault_at, box = 700, 449, 100
    recorder = Recorder(SCHEMA, tmp_path / "m.mcap", black_box_cycles=box).start()
    for k in range(n):
        recorder.push(record_of(k))
        if k == fault_at:
            recorder.fault("joint 3 encoder stale", k)
    stats = recorder.stop()
    assert (stats.records, stats.cycles) == (n, n)
    (path,) = stats.black_boxes
    assert path.endswith(f"m.blackbox-{fault_at}.mcap")
    by_topic, meta = decoded(path)
    check_cycles(by_topic, range(fault_at - box + 1, fault_at + 1))
    ((_, reason),) = by_topic[BLACKBOX_TOPIC]
    assert (reason.reason, reason.fault_cycle, reason.first_cycle, reason.last_cycle) == (
        "joint 3 encoder stale", fault_at, fault_at - box + 1, fault_at)
    main, _ = decoded(tmp_path / "m.mcap")
    check_cycles(main, range(n))
    assert [b.reason for _, b in main[BLACKBOX_TOPIC]] == ["joint 3 encoder stale"]


def test_a_fault_before_the_window_is_full_writes_what_there_is(tmp_path):
    recorder = Recorder(SCHEMA, tmp_path / "m.mcap", black_box_cycles=1000).start()
    for k in range(30):
        recorder.push(record_of(k))
    recorder.fault("stalled peer", 29)
    (path,) = recorder.stop().black_boxes
    by_topic, _ = decoded(path)
    check_cycles(by_topic, range(30))


def test_a_starved_recorder_drops_what_the_ring_cannot_hold_and_says_how_many_and_why(tmp_path):
    """The recorder process stopped (SIGSTOP: starved of CPU) while the loop pushes more than the ring holds: the
    ring's worth is recorded, the rest dropped and counted, the reason names the ring; the file reads back."""
    import os
    import signal

    capacity, n = 64, 200
    recorder = Recorder(SCHEMA, tmp_path / "m.mcap", capacity=capacity).start()
    os.kill(recorder.pid, signal.SIGSTOP)
    try:
        accepted = [recorder.push(record_of(k)) for k in range(n)]
    finally:
        os.kill(recorder.pid, signal.SIGCONT)
    stats = recorder.stop()
    assert accepted == [True] * capacity + [False] * (n - capacity)
    assert (stats.records, stats.cycles, stats.dropped, stats.backlog_max) == (capacity, n, n - capacity, capacity)
    assert f"{n - capacity} records dropped" in stats.loss_reason and f"({capacity} cycles" in stats.loss_reason
    assert "node.recording.ring_cycles" in stats.loss_reason
    by_topic, meta = decoded(tmp_path / "m.mcap")
    check_cycles(by_topic, range(capacity))
    assert meta["/recorder"]["dropped"] == str(n - capacity)


def test_a_recorder_far_behind_at_a_fault_still_writes_the_cycles_before_it():
    """The recorder stopped while the fault comes, then the loop pushes on as fast as it can while the recorder
    catches up: the black box still holds the N cycles up to the fault."""
    import os
    import signal
    import tempfile
    import time
    from pathlib import Path

    capacity, box, fault_at = 64, 20, 39
    with tempfile.TemporaryDirectory() as tmp:
        recorder = Recorder(SCHEMA, Path(tmp) / "m.mcap", capacity=capacity, black_box_cycles=box).start()
        os.kill(recorder.pid, signal.SIGSTOP)
        try:
            for k in range(capacity):
                recorder.push(record_of(k))
                if k == fault_at:
                    recorder.fault("stalled peer", k)
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        deadline = time.monotonic() + 10
        while recorder._ring.pending == capacity and time.monotonic() < deadline:  # until it reads again
            time.sleep(0.001)
        # a loop faster than the recorder pushes on (a full ring drops the rest) until the recorder has read far
        # more than its window holds past the fault
        ring, record, k = recorder._ring, record_of(capacity), capacity
        while ring.written - ring.pending < 1500 and time.monotonic() < deadline:
            record["cycle"], record["t_ns"] = k, 5 * 10**9 + k * PERIOD_NS
            recorder.push(record)
            k += 1
        (path,) = recorder.stop().black_boxes
        by_topic, _ = decoded(path)
        check_cycles(by_topic, range(fault_at - box + 1, fault_at + 1))


def test_the_recorders_backlog_gives_every_record_back_once_in_order_and_stops_taking_when_full():
    """What the recorder takes out of the shared ring before encoding: every record once, oldest first, whatever
    the sizes of takes and writes; when its own backlog is full the rest stays in the ring."""
    from teleop.rt.recorder import _Spill

    rng = np.random.default_rng(5)
    ring, spill = RecordRing(SCHEMA.record_dtype, 16), _Spill(SCHEMA.record_dtype, 40)
    try:
        pushed, written, full_seen = 0, [], False
        for _ in range(300):
            for _ in range(rng.integers(0, 17)):
                if ring.push(record_of(pushed)):
                    pushed += 1
            spill.take(ring)
            assert ring.pending == 0 or spill.held == 40
            full_seen |= ring.pending > 0
            got = spill.oldest(int(rng.integers(0, 30)))
            written += got["cycle"].tolist()
            spill.release(len(got))
        while spill.held or ring.pending:
            spill.take(ring)
            got = spill.oldest(64)
            written += got["cycle"].tolist()
            spill.release(len(got))
        assert written == list(range(pushed)) and pushed > 500 and full_seen
    finally:
        ring.release()


# ---- the ring alone -------------------------------------------------------------------------------------------

def _rss_kib() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))


def test_the_rings_pages_are_resident_from_the_start_so_the_loop_takes_no_page_fault_and_rss_stays_flat():
    capacity = (32 << 20) // SCHEMA.record_dtype.itemsize  # a 32 MiB ring
    before = _rss_kib()
    ring = RecordRing(SCHEMA.record_dtype, capacity)
    try:
        created = _rss_kib()
        record, out = record_of(1), np.empty(4096, SCHEMA.record_dtype)
        for k in range(capacity):  # once around the ring, emptied as it goes
            ring.push(record)
            if k % 4096 == 4095:
                ring.pop(out)
        after = _rss_kib()
    finally:
        ring.release()
    assert created - before > 30 << 10  # KiB: the whole ring at once
    assert after - created < 4 << 10  # filling it adds nothing like its size



def test_a_full_ring_drops_and_counts_and_never_overwrites():
    ring = RecordRing(SCHEMA.record_dtype, 8)
    try:
        accepted = [ring.push(record_of(k)) for k in range(11)]
        assert accepted == [True] * 8 + [False] * 3 and ring.dropped == 3 and ring.written == 8
        out = np.empty(20, SCHEMA.record_dtype)
        assert ring.pop(out) == 8 and out["cycle"][:8].tolist() == list(range(8))
    finally:
        ring.release()


def test_the_ring_keeps_order_across_wrap_around_with_any_batch_size():
    ring = RecordRing(SCHEMA.record_dtype, 7)
    other = ring  # producer and consumer touch disjoint counters: one object may play both
    try:
        rng = np.random.default_rng(3)
        got, k = [], 0
        out = np.empty(5, SCHEMA.record_dtype)
        while k < 200:
            for _ in range(int(rng.integers(0, 8))):
                if ring.push(record_of(k)):
                    k += 1
            n = other.pop(out[: int(rng.integers(1, 6))])
            got += out["cycle"][:n].tolist()
            assert np.array_equal(out["/master/joint_state:q_rad"][:n],
                                  np.array([record_of(c)["/master/joint_state:q_rad"] for c in out["cycle"][:n]]))
        while n := other.pop(out):
            got += out["cycle"][:n].tolist()
        assert got == list(range(k))  # pushes into a full ring were refused, none overwrote
    finally:
        ring.release()


@pytest.mark.parametrize("field, message", [
    (lambda: TelemetryField("q", "float128"), "dtype 'float128' is not one of"),
    (lambda: TelemetryField("Q", "float64"), "'Q': lower_snake_case"),
    (lambda: TelemetryField("q_rad", "float64", (0,)), r"shape \(0,\)"),
    (lambda: TelemetryChannel("/a", "teleop.A", (TelemetryField("cycle", "int64"),)), "without 'timestamp' or 'cycle'"),
    (lambda: TelemetryChannel("a", "teleop.A", (TelemetryField("x", "int64"),)), "topic 'a'"),
])
def test_a_bad_schema_is_refused_naming_the_value(field, message):
    with pytest.raises(ValueError, match=message):
        field()


def test_bad_recorder_sizes_are_refused(tmp_path):
    with pytest.raises(ValueError, match="capacity must be an integer >= 1, got 0"):
        Recorder(SCHEMA, tmp_path / "x.mcap", capacity=0)


# ---- live view ------------------------------------------------------------------------------------------------

def test_the_live_view_serves_the_channels_to_a_foxglove_websocket_client(tmp_path):
    """A client on loopback: advertised channels with our protobuf schemas, then binary message data (opcode 1,
    subscription id, log time, payload) that decodes to the pushed cycle. foxglove-sdk 0.30 speaks
    foxglove.sdk.v1, the successor of foxglove.websocket.v1 with the same framing; the client offers both."""
    import struct
    import time

    from websockets.sync.client import connect

    from teleop.rt.recorder import message_class

    recorder = Recorder(SCHEMA, tmp_path / "live.mcap", live="127.0.0.1:0").start()
    try:
        assert recorder.live_port
        with connect(f"ws://127.0.0.1:{recorder.live_port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                     open_timeout=10) as ws:
            assert ws.subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
            advertised = {}
            deadline = time.monotonic() + 10
            while len(advertised) < len(SCHEMA.channels) and time.monotonic() < deadline:
                msg = json.loads(ws.recv(timeout=5))
                if msg["op"] == "advertise":
                    advertised |= {c["topic"]: c for c in msg["channels"]}
            assert advertised.keys() == {c.topic for c in SCHEMA.channels}
            assert advertised["/loop/timing"]["encoding"] == "protobuf"
            assert advertised["/loop/timing"]["schemaName"] == "teleop.test.LoopTiming"
            channel = advertised["/loop/timing"]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channel["id"]}]}))
            body = None
            k = 0
            while body is None and k < 5000:  # bounded: 5 s of cycles at most
                recorder.push(record_of(k))
                k += 1
                try:
                    frame = ws.recv(timeout=0.001)
                except TimeoutError:
                    continue
                if isinstance(frame, bytes) and frame[0] == 1:
                    sub, log_time = struct.unpack_from("<IQ", frame, 1)
                    body = message_class(SCHEMA.channels[1]).FromString(frame[13:])
            assert body is not None and sub == 7
            want = record_of(body.cycle)
            assert log_time == want["t_ns"]
            assert (body.lateness_ns, body.overrun) == (want["/loop/timing:lateness_ns"], want["/loop/timing:overrun"])
    finally:
        stats = recorder.stop()
    assert stats.records == stats.cycles == k


def test_a_bad_live_address_is_refused_naming_the_option(tmp_path):
    with pytest.raises(ValueError, match=r"--live 'localhost': HOST:PORT wanted"):
        Recorder(SCHEMA, tmp_path / "x.mcap", live="localhost")


def test_a_record_of_another_schema_is_refused_by_the_ring():
    ring = RecordRing(SCHEMA.record_dtype, 4)
    try:
        with pytest.raises(ValueError, match="one record of dtype"):
            ring.push(np.zeros(2, SCHEMA.record_dtype))
        with pytest.raises(ValueError, match="one record of dtype"):
            ring.push(np.zeros((), [("cycle", np.int64)]))
        assert ring.written == 0 and ring.dropped == 0
    finally:
        ring.release()


def test_bench_recorder_prints_one_json_object_with_records_equal_to_cycles():
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "bench", "recorder", "--seconds", "0.3", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert result["records"] == result["cycles"] == 300 and result["dropped"] == 0 and result["ok"]
    assert 0 < result["push_ns_p50"] <= result["push_ns_p99"] <= result["push_ns_max"]
    bad = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "bench", "recorder", "--seconds", "0"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--seconds = 0.0: allowed > 0" in bad.stderr


def test_a_recorder_that_cannot_open_its_file_fails_to_start_and_leaves_no_process(tmp_path, capfd):
    from teleop.rt.recorder import RecorderError

    recorder = Recorder(SCHEMA, tmp_path / "no-such-dir" / "m.mcap")
    with pytest.raises(RecorderError) as err:
        recorder.start(timeout_s=20)
    assert str(err.value) == (f"recorder for {tmp_path / 'no-such-dir' / 'm.mcap'} did not start: cannot write "
                              f"{tmp_path / 'no-such-dir' / 'm.mcap.part'}: No such file or directory")
    assert not recorder._process.is_alive()
    assert "Traceback" not in capfd.readouterr().err  # the recorder process tells its error, it prints none


def test_a_live_address_the_recorder_cannot_serve_on_is_its_start_error_without_a_traceback(tmp_path, capfd):
    import socket

    from teleop.rt.recorder import RecorderError

    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        recorder = Recorder(SCHEMA, tmp_path / "m.mcap", live=f"127.0.0.1:{port}")
        with pytest.raises(RecorderError) as err:
            recorder.start(timeout_s=20)
    assert str(err.value).startswith(f"recorder for {tmp_path / 'm.mcap'} did not start: live view on "
                                     f"ws://127.0.0.1:{port}: "), str(err.value)
    assert "Address already in use" in str(err.value)
    assert not recorder._process.is_alive() and not list(tmp_path.iterdir())
    assert "Traceback" not in capfd.readouterr().err


def test_the_live_address_check_names_what_gave_it(tmp_path):
    """check_live binds as the live server does, before a recorder process is started for it."""
    import socket

    from teleop.errors import ConfigError
    from teleop.rt.recorder import check_live

    check_live("127.0.0.1:0", "--live '127.0.0.1:0'")
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        with pytest.raises(ConfigError, match=rf"^node.toml: node.recording.live = '127.0.0.1:{port}': cannot serve "
                                              rf"on 127.0.0.1, port {port}: Address already in use$"):
            check_live(f"127.0.0.1:{port}", f"node.toml: node.recording.live = '127.0.0.1:{port}'")
    with pytest.raises(ConfigError, match=r"^--live '192.0.2.1:8765': cannot serve on 192.0.2.1, port 8765: Cannot "
                                          r"assign requested address$"):
        check_live("192.0.2.1:8765", "--live '192.0.2.1:8765'")


def test_each_cores_own_record_goes_through_the_recorder_on_its_schema(tmp_path):
    """The cores' schemas (node channels and their own) as the recorder process writes them: a lockstep run's
    records, pushed as a node pushes them, come back on every channel with the cores' values."""
    from teleop.rt.config import load_master_config, load_slave_config, read_toml
    from teleop.rt.lockstep import LockstepSimulation
    from teleop.schema import build
    from teleop.sim_hw.scenarios import free_space
    from teleop.sim_hw.sim_config import SimConfig
    from core_helpers import ROOT

    sim = LockstepSimulation(load_master_config(ROOT / "config/master.toml"),
                             load_slave_config(ROOT / "config/slave.toml"),
                             build(SimConfig, read_toml(ROOT / "config/sim.toml"), "sim.toml"), free_space())
    cores = (sim.master_core, sim.slave_core)
    n = 120
    kept = {core.side: [] for core in cores}
    recorders = [Recorder(core.schema, tmp_path / f"{core.side}.mcap").start() for core in cores]
    try:
        for k in range(n):
            sim.step()
            for core, recorder in zip(cores, recorders):
                assert recorder.push(core.record)
                kept[core.side].append(core.record.copy())
    finally:
        stats = [r.stop() for r in recorders]
    assert [(s.records, s.cycles, s.dropped) for s in stats] == [(n, n, 0)] * 2
    for core in cores:
        by_topic, _ = decoded(tmp_path / f"{core.side}.mcap")
        assert set(by_topic) >= {c.topic for c in core.schema.channels}
        for ch in core.schema.channels:  # per-cycle channels hold every cycle, on-change ones their first
            sequences = sorted(m.sequence for m, _ in by_topic[ch.topic])
            assert sequences == list(range(n)) if not ch.on_change else sequences[0] == 0, ch.topic
        schema, back = read_records(tmp_path / f"{core.side}.mcap")  # every cycle's record, whole
        assert schema.record_dtype == core.schema.record_dtype and len(back) == n
        want = np.concatenate([r.reshape(1) for r in kept[core.side]])
        for ch in core.schema.channels:
            for f in ch.fields:
                name = f"{ch.topic}:{f.name}"
                expected = quantised(want[name], f.step) if f.dtype.startswith("float") else want[name]
                np.testing.assert_array_equal(back[name], expected, err_msg=name)


def test_a_recorder_whose_loop_process_dies_writes_what_it_got_finishes_the_file_and_exits(tmp_path):
    """A node killed with SIGKILL never calls stop(): its orphaned recorder notices, keeps every pushed cycle in a
    readable file and leaves no process behind."""
    import multiprocessing
    import os
    import signal
    import time

    n = 500
    path = tmp_path / "master.mcap"
    ready = multiprocessing.get_context("fork").Event()

    def loop_process():  # the node: starts its recorder, pushes, tells the test its recorder's pid, then hangs
        recorder = Recorder(SCHEMA, path).start()
        for k in range(n):
            recorder.push(record_of(k))
        (tmp_path / "recorder.pid").write_text(str(recorder._process.pid))
        ready.set()
        time.sleep(60)

    node = multiprocessing.get_context("fork").Process(target=loop_process)
    node.start()
    try:
        assert ready.wait(30)
        recorder_pid = int((tmp_path / "recorder.pid").read_text())
        os.kill(node.pid, signal.SIGKILL)
        node.join(10)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and os.path.exists(f"/proc/{recorder_pid}") and not _zombie(recorder_pid):
            time.sleep(0.05)
        assert not os.path.exists(f"/proc/{recorder_pid}") or _zombie(recorder_pid), "the recorder is still running"
    finally:
        if node.is_alive():
            node.kill()
            node.join()
    by_topic, meta = decoded(path)
    check_cycles(by_topic, range(n))
    assert meta["/recorder"]["records"] == str(n)
    assert not list(tmp_path.glob("*.part"))


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return False
