"""`teleop log info`: channels, counts, duration, gaps, faults and black boxes of any MCAP recording: those of
today's recorders (protobuf, zstd chunks, no message indexes) and hand-made JSON and protobuf ones."""

from __future__ import annotations

import json

import numpy as np
import pytest
from log_files import PERIOD_NS, PERIOD_S, write_cycles, write_node_log, write_protobuf_node_log

from teleop.rt.cli import main
from teleop.rt.log_info import find_gaps, log_info, topic_kind
from teleop.rt.mcap_log import LogFileError
from log_files import lockstep_parts

N = 300
CHANNELS = tuple(c for part in lockstep_parts() for c in part.channels)  # a lockstep recording's, in file order
PER_CYCLE = tuple(c for c in CHANNELS if not c.on_change)


@pytest.fixture(scope="module")
def complete(tmp_path_factory):
    path = tmp_path_factory.mktemp("info") / "run.mcap"
    write_cycles(path, N)
    return path


def test_a_complete_cycle_recording_lists_every_channel_with_its_schema_and_count(complete):
    r = log_info(complete)
    assert [(c["topic"], c["schema"], c["messages"]) for c in r["channels"]] == \
        [(ch.topic, ch.schema_name, N) for ch in CHANNELS] + [("/blackbox", "teleop.BlackBox", 0)]
    assert r["n_cycles_recorded"] == N and r["incomplete_channels"] == {}
    assert r["duration_s"] == pytest.approx((N - 1) * PERIOD_S, abs=1e-12)
    assert r["period_ms"] == 1.0 and r["period_source"] == "metadata"
    on_change = {ch.topic for ch in CHANNELS if ch.on_change}
    assert on_change and all(c["on_change"] == (c["topic"] in on_change) for c in r["channels"])
    assert all(c["periodic"] and c["gaps"] == 0 for c in r["channels"] if c["topic"] in {ch.topic for ch in PER_CYCLE})
    assert r["ok"] and r["problems"] == [] and r["n_faults"] == 0 and r["truncated"] is None
    assert r["metadata"]["/metadata"]["scenario"] == "test"


def test_a_time_step_longer_than_the_period_is_a_gap_on_every_channel(tmp_path):
    t = np.arange(N) * PERIOD_S
    t[150:] += 3 * PERIOD_S  # cycles 150.. three periods late: 3 cycles missing between 149 and 150
    write_cycles(tmp_path / "gap.mcap", N, t_s=t)
    r = log_info(tmp_path / "gap.mcap")
    assert r["n_gaps"] == len(PER_CYCLE) and r["missing_cycles"] == 3 * len(PER_CYCLE)  # on-change: not checked
    first = r["gaps"][0]
    assert first["after_sequence"] == 149 and first["step_ms"] == pytest.approx(4.0)
    assert first["missing_cycles"] == 3 and first["after_s"] == pytest.approx(0.149)
    assert not r["ok"] and "gaps" in r["problems"][0]


def test_missing_sequence_numbers_are_gaps_even_at_the_regular_time_step(tmp_path):
    seq = [k for k in range(200) if not 50 <= k < 55]  # 5 cycles lost, times re-stamped contiguously
    write_node_log(tmp_path / "seq.mcap", seq, [k * PERIOD_NS for k in range(len(seq))],
                   metadata={"period_ns": str(PERIOD_NS)})
    r = log_info(tmp_path / "seq.mcap")
    assert r["n_gaps"] == 1 and r["gaps"][0]["after_sequence"] == 49 and r["gaps"][0]["missing_cycles"] == 5
    assert r["period_source"] == "metadata" and r["n_cycles_recorded"] is None


@pytest.mark.parametrize("use_sequence", [True, False])
def test_gaps_count_exactly_the_cycles_removed(use_sequence):
    rng = np.random.default_rng(1)
    for _ in range(20):
        kept = np.sort(rng.choice(2000, size=1800, replace=False))
        kept = np.concatenate([[0], kept[(kept > 0) & (kept < 1999)], [1999]])
        seq = kept if use_sequence else np.zeros_like(kept)  # all-zero sequences: time steps alone
        gaps = find_gaps("/x", seq, kept * PERIOD_NS, PERIOD_NS)
        assert sum(g.missing_cycles for g in gaps) == 2000 - len(kept)
        assert all(g.step_ns > PERIOD_NS for g in gaps)


def test_wake_jitter_below_half_a_period_is_not_a_gap():
    rng = np.random.default_rng(2)
    t = np.arange(5000) * PERIOD_NS + rng.integers(0, PERIOD_NS // 4, 5000)  # late wakes up to 250 us
    assert find_gaps("/x", np.arange(5000), t, PERIOD_NS) == []


def test_without_metadata_the_period_is_the_busiest_channels_median_step(tmp_path):
    write_node_log(tmp_path / "p.mcap", list(range(100)), [k * 2 * PERIOD_NS for k in range(100)])
    r = log_info(tmp_path / "p.mcap")
    assert r["period_ms"] == 2.0 and "median step of /node/state" in r["period_source"] and r["ok"]


def test_faults_and_black_boxes_are_listed_with_time_and_content_and_fail_the_check(tmp_path):
    times = [k * PERIOD_NS for k in range(100)]
    write_node_log(tmp_path / "f.mcap", list(range(100)), times,
                   faults=[(40 * PERIOD_NS, {"reason": "EMCY 0x2310 on joint 3", "joint": 3})],
                   black_boxes=[41 * PERIOD_NS], attachment="black_box_slave.npz")
    r = log_info(tmp_path / "f.mcap")
    assert r["n_faults"] == 1 and r["faults"][0]["content"]["reason"] == "EMCY 0x2310 on joint 3"
    assert r["faults"][0]["t_s"] == pytest.approx(0.040)
    assert r["n_black_boxes"] == 2 and r["black_boxes"][0]["topic"] == "/node/black_box"
    assert r["black_boxes"][1] == {"attachment": "black_box_slave.npz", "t_s": pytest.approx(0.099), "size_bytes": 64}
    kinds = {c["topic"]: (c["kind"], c["periodic"]) for c in r["channels"]}
    assert kinds["/node/faults"] == ("fault", False) and kinds["/node/black_box"] == ("black_box", False)
    assert not r["ok"] and r["problems"] == ["1 faults recorded"]


@pytest.mark.parametrize("topic, kind", [("/slave/faults", "fault"), ("/hal/can0/emcy", "fault"),
                                         ("/link/errors", "fault"), ("/slave/black_box", "black_box"),
                                         ("/blackbox/master", "black_box"), ("/slave/joint_state", "data"), ("/hal/error_counters", "data"),
                                         ("/hal/drive_emcy", "fault"),
                                         ("/safety/default_limits", "data")])
def test_topic_kinds(topic, kind):
    assert topic_kind(topic) == kind


@pytest.mark.parametrize("encoding", ["cdr", "protobuf"])
def test_a_channel_that_cannot_be_decoded_is_counted_and_checked_like_any_other(tmp_path, encoding):
    write_node_log(tmp_path / "b.mcap", list(range(50)), [k * PERIOD_NS for k in range(50)], binary_messages=50,
                   binary_encoding=encoding)
    raw = {c["topic"]: c for c in log_info(tmp_path / "b.mcap")["channels"]}["/node/raw"]
    assert raw["messages"] == 50 and raw["message_encoding"] == encoding and raw["periodic"]


def test_protobuf_faults_are_listed_with_their_decoded_content(tmp_path):
    write_protobuf_node_log(tmp_path / "pf.mcap", 100, faults=[(40 * PERIOD_NS, "EMCY 0x2310 on joint 3")])
    r = log_info(tmp_path / "pf.mcap")
    (fault,) = r["faults"]
    assert fault["t_s"] == pytest.approx(0.040) and fault["content"]["message"] == "EMCY 0x2310 on joint 3"
    assert fault["content"]["level"] == "ERROR" and fault["content"]["timestamp"] == {"sec": 0, "nsec": 40_000_000}
    assert r["problems"] == ["1 faults recorded"]


@pytest.fixture(scope="module")
def long_recording(tmp_path_factory):
    """A cycle recording of several zstd chunks (mcap's 1 MiB chunk size), no message indexes between them."""
    from mcap.records import Chunk, MessageIndex
    from mcap.stream_reader import StreamReader

    path = tmp_path_factory.mktemp("long") / "long.mcap"
    write_cycles(path, 3000)
    with path.open("rb") as f:
        kinds = [type(r) for r in StreamReader(f, emit_chunks=True).records]
    assert kinds.count(Chunk) >= 2 and MessageIndex not in kinds
    return path


@pytest.mark.parametrize("keep", [0.75, 0.999])
def test_a_truncated_recording_without_message_indexes_reports_what_it_holds_and_fails_the_check(
        tmp_path, long_recording, keep):
    data = long_recording.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: int(len(data) * keep)])
    r = log_info(tmp_path / "cut.mcap")
    assert r["truncated"] and not r["ok"] and r["problems"][0].startswith("incomplete file")
    if keep < 0.9:  # cut inside the last chunk: the complete chunks before it are read
        assert 0 < r["n_messages"] < 3000 * len(CHANNELS)
        assert set(r["incomplete_channels"]) == {ch.topic for ch in PER_CYCLE}  # fewer than /record states
        counts = [c["messages"] for c in r["channels"] if c["topic"] != "/blackbox"]
        assert max(counts) - min(counts) <= 1  # written cycle by cycle: the cut splits at most one cycle
    else:  # cut in the summary: every message is there, the footer is not
        assert r["n_messages"] == 3000 * len(CHANNELS) and r["incomplete_channels"] == {}
    assert r["n_gaps"] == 0


def test_a_recording_of_the_recorder_process_with_a_fault_lists_its_black_box(tmp_path):
    from test_recorder import SCHEMA, record_of

    from teleop.rt.recorder import BLACKBOX_TOPIC, Recorder

    n, fault_at = 200, 150
    recorder = Recorder(SCHEMA, tmp_path / "m.mcap", black_box_cycles=50).start()
    for k in range(n):
        recorder.push(record_of(k))
        if k == fault_at:
            recorder.fault("joint 3 encoder stale", k)
    (box_path,) = recorder.stop().black_boxes
    r = log_info(tmp_path / "m.mcap")
    counts = {c["topic"]: c["messages"] for c in r["channels"]}
    assert counts == {**{ch.topic: n for ch in SCHEMA.channels}, BLACKBOX_TOPIC: 1}
    assert r["period_ms"] == pytest.approx(PERIOD_NS / 1e6) and r["n_gaps"] == 0 and r["truncated"] is None
    (box,) = r["black_boxes"]
    assert box["topic"] == BLACKBOX_TOPIC and box["content"]["reason"] == "joint 3 encoder stale"
    assert (box["content"]["first_cycle"], box["content"]["last_cycle"]) == (fault_at - 49, fault_at)
    assert r["ok"]  # a black box is listed; only faults fail the check
    box_info = log_info(box_path)
    assert {c["topic"]: c["messages"] for c in box_info["channels"]}[SCHEMA.channels[0].topic] == 50


@pytest.mark.parametrize("content, expected", [(None, "cannot open"), (b"", "empty or not an MCAP file"),
                                               (b"not an mcap file at all\n" * 10, "not an MCAP file")])
def test_a_missing_or_corrupt_file_is_one_line_and_exit_2(tmp_path, capsys, content, expected):
    path = tmp_path / "bad.mcap"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(LogFileError, match=expected):
        log_info(path)
    for command in ("info", "plot", "export"):
        extra = ["--csv", str(tmp_path / "csv")] if command == "export" else []
        assert main(["log", command, str(path), *extra]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(path) in err and expected in err


def test_cli_exit_code_follows_the_check_and_json_is_one_object(tmp_path, complete, capsys):
    assert main(["log", "info", str(complete), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
    times = [k * PERIOD_NS for k in range(100)]
    write_node_log(tmp_path / "f.mcap", list(range(100)), times, faults=[(5 * PERIOD_NS, {"reason": "x"})])
    assert main(["log", "info", str(tmp_path / "f.mcap")]) == 1
    out = capsys.readouterr().out
    assert "CHECK FAILED: 1 faults recorded" in out and "/node/faults" in out


def test_the_file_of_a_recorder_process_killed_mid_run_reads_up_to_its_last_complete_chunk(tmp_path):
    import os
    import signal
    import time

    from test_recorder import SCHEMA, record_of

    from teleop.rt.recorder import Recorder, RecorderError

    n = 15000  # about three of mcap's 1 MiB chunks of these records
    recorder = Recorder(SCHEMA, tmp_path / "m.mcap").start()
    deadline = time.monotonic() + 60.0
    for k in range(n):
        while not recorder.push(record_of(k)):  # a full ring: let the recorder catch up
            assert time.monotonic() < deadline, "the recorder does not drain its ring"
            time.sleep(0.001)
    while recorder._ring.pending:
        assert time.monotonic() < deadline, "the recorder does not drain its ring"
        time.sleep(0.005)
    part = tmp_path / "m.mcap.part"
    # taken from the ring is not yet written: on a loaded machine the recorder's backlog is still being encoded
    while not (part.exists() and part.stat().st_size > 200_000):  # a whole chunk on disk (~260 kB compressed)
        assert time.monotonic() < deadline, "the recorder writes no chunk"
        time.sleep(0.005)
    os.kill(recorder._process.pid, signal.SIGKILL)  # a crash: no summary, no footer, the file left as .part
    with pytest.raises(RecorderError, match="exited without finishing the file"):
        recorder.stop()
    r = log_info(tmp_path / "m.mcap.part")
    assert r["truncated"] and not r["ok"] and r["n_gaps"] == 0
    counts = [c["messages"] for c in r["channels"] if c["kind"] == "data"]
    assert len(counts) == len(SCHEMA.channels)
    assert 0 < min(counts) and max(counts) - min(counts) <= 1 and max(counts) < n
