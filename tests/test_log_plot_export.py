"""`teleop log plot` and `teleop log export`: a readable figure, CSVs whose values read back exactly (protobuf
recordings of today's recorder, decoded from their stored schemas alone, and JSON ones), units in the column
names, unknown channels refused with the list of those there."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from log_files import (PERIOD_NS, lockstep_parts, transform_of, write_cycles, write_dicts, write_json_channel,
                       write_node_log, write_protobuf_node_log)

from teleop.controllers.telemetry_schema import key, quantised
from teleop.rt.cli import main
from teleop.rt.log_export import csv_name
from teleop.rt.log_table import build_table, flatten, unit_suffix
from teleop.rt.log_decode import UndecodableChannel, decoder
from teleop.rt.mcap_log import LogChannel, LogMessage, load_all

N = 300
CHANNELS = tuple(c for part in lockstep_parts() for c in part.channels)  # a lockstep recording's, in file order


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    return path, write_cycles(path, N)


def _read_csv(path):
    with path.open() as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def _as_recorded(run, ch, f) -> np.ndarray:
    """The values of field f of channel ch as the recording keeps them (floats to their unit's step, float32)."""
    values = run.records[key(ch, f)]
    return quantised(values, f.step).astype(float) if f.dtype.startswith("float") else values


def test_export_writes_one_csv_per_channel_whose_values_read_back_exactly(recording, tmp_path, capsys):
    path, run = recording
    assert main(["log", "export", str(path), "--csv", str(tmp_path / "csv"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert [f["topic"] for f in result["files"]] == [ch.topic for ch in CHANNELS] + ["/blackbox"]
    assert all(f["rows"] == (0 if f["topic"] == "/blackbox" else N) for f in result["files"])
    assert result["skipped"] == {}
    by_topic = {ch.topic: ch for ch in CHANNELS}
    fields = {(ch.topic, f.name): f for ch in CHANNELS for f in ch.fields}
    header, rows = _read_csv(tmp_path / "csv" / "slave.joint_state.csv")
    col = {name: [r[i] for r in rows] for i, name in enumerate(header)}
    assert [int(v) for v in col["sequence"]] == list(range(N))
    assert [int(v) for v in col["log_time_ns"]] == list(range(0, N * PERIOD_NS, PERIOD_NS))
    q = _as_recorded(run, by_topic["/slave/joint_state"], fields["/slave/joint_state", "q_rad"])
    for j in range(7):
        assert np.array_equal(np.array(col[f"q_rad[{j}]"], dtype=float), q[:, j])
    header, rows = _read_csv(tmp_path / "csv" / "slave.tool.csv")
    psi = _as_recorded(run, by_topic["/slave/tool"], fields["/slave/tool", "psi_rad"])
    assert np.array_equal([float(r[header.index("psi_rad")]) for r in rows], psi)
    header, rows = _read_csv(tmp_path / "csv" / "sim.environment.csv")
    fz = _as_recorded(run, by_topic["/sim/environment"], fields["/sim/environment", "force_n"])[:, 2]
    assert np.array_equal([float(r[header.index("force_n[2]")]) for r in rows], fz)
    header, rows = _read_csv(tmp_path / "csv" / "slave.link_loss.csv")
    fresh = run.records["/slave/link_loss:fresh"]
    assert [r[header.index("fresh")] for r in rows] == ["true" if v else "false" for v in fresh]


def test_every_value_of_every_channel_of_a_lockstep_recording_is_in_its_csv_column(recording, tmp_path):
    path, run = recording
    assert main(["log", "export", str(path), "--csv", str(tmp_path)]) == 0
    for ch in CHANNELS:
        header, rows = _read_csv(tmp_path / csv_name(ch.topic))
        col = {name: [r[i] for r in rows] for i, name in enumerate(header)}
        assert [int(v) for v in col["timestamp_ns"]] == list(range(0, N * PERIOD_NS, PERIOD_NS)), ch.topic
        assert [int(v) for v in col["cycle"]] == list(range(N)), ch.topic
        for f in ch.fields:
            values = _as_recorded(run, ch, f)
            if f.shape:  # a row: one column per component
                got = np.array([[float(v) for v in col[f"{f.name}[{j}]"]] for j in range(f.shape[0])]).T
            elif values.dtype == np.bool_:
                got = np.array([v == "true" for v in col[f.name]])
            else:
                got = np.array(col[f.name], dtype=values.dtype)
            assert np.array_equal(got, values), (ch.topic, f.name)
        assert len(header) == len(set(header))  # no column twice


def test_exported_columns_carry_units_where_known(recording, tmp_path):
    path, _ = recording
    assert main(["log", "export", str(path), "--csv", str(tmp_path)]) == 0
    header, _ = _read_csv(tmp_path / "slave.tool.csv")
    assert header[2:] == ["timestamp_ns", "cycle", "p_m[0]", "p_m[1]", "p_m[2]", "quat[0]", "quat[1]", "quat[2]",
                          "quat[3]", "psi_rad"]
    header, _ = _read_csv(tmp_path / "master.joint_state.csv")
    assert {h.split("[")[0] for h in header} == {"log_time_ns", "sequence", "timestamp_ns", "cycle", "q_rad",
                                                 "qd_rad_per_s", "current_a"}


def test_units_come_from_the_schema_description_when_the_name_has_none(tmp_path):
    write_node_log(tmp_path / "n.mcap", list(range(10)), [k * PERIOD_NS for k in range(10)])
    contents, messages = load_all(tmp_path / "n.mcap")
    (channel,) = [c for c in contents.channels.values() if c.topic == "/node/state"]
    table = build_table(channel, messages)
    assert list(table.columns) == ["log_time_ns", "sequence", "angle_rad", "torques_nm[0]", "torques_nm[1]",
                                   "load_pct", "mode"]
    assert table.columns["torques_nm[1]"] == [-float(k) for k in range(10)]


def test_foxglove_translations_are_in_metres_and_timestamps_one_ns_column(tmp_path):
    write_protobuf_node_log(tmp_path / "tf.mcap", 20)
    contents, messages = load_all(tmp_path / "tf.mcap")
    (channel,) = [c for c in contents.channels.values() if c.topic == "/node/tf"]
    table = build_table(channel, [m for m in messages if m.channel_id == channel.channel_id])
    assert list(table.columns)[2:] == ["timestamp_ns", "parent_frame_id", "child_frame_id", "translation.x_m",
                                       "translation.y_m", "translation.z_m", "rotation.x", "rotation.y",
                                       "rotation.z", "rotation.w"]
    assert table.columns["timestamp_ns"] == [k * PERIOD_NS for k in range(20)]
    assert table.columns["translation.x_m"] == [transform_of(k).translation.x for k in range(20)]
    assert table.columns["child_frame_id"] == [f"tool{k % 3}" for k in range(20)]


def test_a_protobuf_channel_and_a_json_channel_of_the_same_values_give_one_table(tmp_path):
    write_protobuf_node_log(tmp_path / "pb.mcap", 30)
    contents, messages = load_all(tmp_path / "pb.mcap")
    (channel,) = [c for c in contents.channels.values() if c.topic == "/node/tf"]
    mine = [m for m in messages if m.channel_id == channel.channel_id]
    as_json = [{"timestamp": {"sec": 0, "nsec": k * PERIOD_NS}, "parent_frame_id": "slave_base",
                "child_frame_id": f"tool{k % 3}", "translation": {"x": t.translation.x, "y": t.translation.y,
                                                                  "z": t.translation.z},
                "rotation": {"x": t.rotation.x, "y": t.rotation.y, "z": t.rotation.z, "w": t.rotation.w}}
               for k, t in ((k, transform_of(k)) for k in range(30))]
    write_dicts(tmp_path / "js.mcap", "/node/tf", "foxglove.FrameTransform", as_json)
    json_contents, json_messages = load_all(tmp_path / "js.mcap")
    assert build_table(channel, mine).columns == \
        build_table(next(iter(json_contents.channels.values())), json_messages).columns


def test_protobuf_messages_that_do_not_decode_are_counted_and_left_out(tmp_path):
    write_protobuf_node_log(tmp_path / "c.mcap", 10, corrupt=3)
    contents, messages = load_all(tmp_path / "c.mcap")
    (channel,) = [c for c in contents.channels.values() if c.topic == "/node/tf"]
    table = build_table(channel, [m for m in messages if m.channel_id == channel.channel_id])
    assert table.undecodable == 3 and table.columns["sequence"] == list(range(10))


@pytest.mark.parametrize("encoding, reason", [
    ("cdr", "message encoding 'cdr' is not decoded (only json, protobuf)"),
    ("protobuf", "protobuf schema 'test.Raw' is not a usable FileDescriptorSet")])
def test_a_channel_that_cannot_be_decoded_says_why(tmp_path, encoding, reason):
    write_node_log(tmp_path / "b.mcap", [0], [0], binary_messages=1, binary_encoding=encoding)
    contents, _ = load_all(tmp_path / "b.mcap")
    (raw,) = [c for c in contents.channels.values() if c.topic == "/node/raw"]
    with pytest.raises(UndecodableChannel, match=reason.replace("(", r"\(").replace(")", r"\)")):
        decoder(raw)


def test_unit_suffix_never_doubles_a_unit_the_name_already_has():
    ch = LogChannel(1, "/x", "json", "s", "jsonschema", {"properties": {
        "force_n": {"description": "force [N]"}, "t": {"description": "time [s]"}}})
    assert unit_suffix(ch, "force_n") == "" and unit_suffix(ch, "t") == "_s" and unit_suffix(ch, "other") == ""


def test_flatten_keeps_every_leaf_once_and_joins_times():
    out = {}
    flatten({"timestamp": {"sec": 2, "nsec": 5}, "a": {"b": [1, {"c": None}]}, "s": "x"}, "", out)
    assert out == {"timestamp_ns": 2_000_000_005, "a.b[0]": 1, "a.b[1].c": None, "s": "x"}


def test_messages_of_differing_shape_share_one_table_with_empty_cells(tmp_path):
    write_json_channel(tmp_path / "h.mcap", "/events", [{"a": 1}, {"a": 2, "b": [True]}, {"b": [False]}, "x", {"a": 4}])
    contents, messages = load_all(tmp_path / "h.mcap")
    table = build_table(next(iter(contents.channels.values())), messages)
    assert table.columns == {"log_time_ns": [0, 1_000_000, 2_000_000, 4_000_000], "sequence": [0, 1, 2, 4],
                             "a": [1, 2, None, 4], "b[0]": [None, True, False, None]}
    assert table.undecodable == 1  # "x" is JSON but not an object: counted, left out
    assert np.array_equal(table.numeric("a"), [1.0, 2.0, np.nan, 4.0], equal_nan=True)


def test_channels_that_cannot_be_decoded_are_skipped_by_name(tmp_path, capsys):
    write_node_log(tmp_path / "b.mcap", list(range(20)), [k * PERIOD_NS for k in range(20)], binary_messages=20)
    assert main(["log", "export", str(tmp_path / "b.mcap"), "--csv", str(tmp_path / "csv")]) == 0
    assert "skipped /node/raw: message encoding 'cdr'" in capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "csv").iterdir()) == [csv_name("/node/state")]


def test_plot_draws_a_panel_per_vector_and_leaves_out_clocks_and_counters(recording, tmp_path, capsys):
    import matplotlib.image

    path, _ = recording
    out = tmp_path / "fig.png"
    assert main(["log", "plot", str(path), "--channels", "/slave/wrench,slave/state,/sim/environment", "--out",
                 str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["channels"] == ["/slave/wrench", "/slave/state", "/sim/environment"]
    assert result["panels"] == ["/slave/wrench force_n", "/slave/wrench torque_nm", "/slave/state",
                                "/sim/environment force_n", "/sim/environment torque_nm"]
    five = matplotlib.image.imread(out)
    assert main(["log", "plot", str(path), "--channels", "/slave/state", "--out", str(tmp_path / "one.png")]) == 0
    one = matplotlib.image.imread(tmp_path / "one.png")
    assert five.shape[0] > 3 * one.shape[0]  # the figure grows with its panels instead of squeezing them


def test_plot_draws_every_channel_by_default_and_names_those_it_cannot(tmp_path, capsys):
    write_node_log(tmp_path / "n.mcap", list(range(50)), [k * PERIOD_NS for k in range(50)], binary_messages=50)
    assert main(["log", "plot", str(tmp_path / "n.mcap"), "--json"]) == 0  # --out defaults to FILE.png
    result = json.loads(capsys.readouterr().out)
    assert result["out"] == str(tmp_path / "n.png") and (tmp_path / "n.png").exists()
    assert result["panels"] == ["/node/state", "/node/state torques_nm"]  # angle_rad and load_pct share a panel
    assert result["skipped"] == {"/node/raw": "message encoding 'cdr' is not decoded (only json, protobuf)"}


def test_plot_marks_faults_on_the_time_axis(tmp_path, capsys):
    write_node_log(tmp_path / "f.mcap", list(range(50)), [k * PERIOD_NS for k in range(50)],
                   faults=[(20 * PERIOD_NS, {"reason": "x"})], black_boxes=[21 * PERIOD_NS])
    assert main(["log", "plot", str(tmp_path / "f.mcap"), "--out", str(tmp_path / "f.png"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["fault_marks"] == 2 and (tmp_path / "f.png").stat().st_size > 0


def test_an_unknown_channel_is_exit_2_listing_the_channels_there(recording, tmp_path, capsys):
    path, _ = recording
    for command, extra in (("plot", ["--out", str(tmp_path / "x.png")]), ("export", ["--csv", str(tmp_path)])):
        assert main(["log", command, str(path), "--channels", "/slave/wrench", "/slave/wrnech", *extra]) == 2
        err = capsys.readouterr().err
        assert "'/slave/wrnech'" in err and all(ch.topic in err for ch in CHANNELS)
    assert not (tmp_path / "x.png").exists()


def test_plot_never_writes_over_the_recording_it_reads(recording, tmp_path, capsys):
    """The default --out is FILE with the suffix .png: for a recording named rec.png that is the recording itself,
    so it is refused (not renamed: the figure would not be where it is looked for), as an --out naming it is."""
    path, _ = recording
    named_like_a_figure = tmp_path / "rec.png"
    named_like_a_figure.write_bytes(path.read_bytes())
    assert main(["log", "plot", str(named_like_a_figure)]) == 2
    err = capsys.readouterr().err
    assert f"{named_like_a_figure}: the default --out (FILE with the suffix .png) is the recording itself" in err
    assert "give --out" in err
    (tmp_path / "sub").mkdir()
    assert main(["log", "plot", str(named_like_a_figure), "--out", str(tmp_path / "sub" / ".." / "rec.png")]) == 2
    err = capsys.readouterr().err
    assert "--out " in err and f"is the recording ({named_like_a_figure}), which this run reads" in err
    assert named_like_a_figure.read_bytes() == path.read_bytes()
    assert main(["log", "plot", str(named_like_a_figure), "--out", str(tmp_path / "fig.png")]) == 0  # elsewhere: drawn


def test_an_export_that_cannot_write_a_csv_says_which_in_one_line(recording, tmp_path, capsys):
    """A folder where a CSV goes: exit 2 naming --csv and the file, with the system's reason, no traceback."""
    path, _ = recording
    (tmp_path / "ex6" / csv_name("/master/state")).mkdir(parents=True)
    assert main(["log", "export", str(path), "--csv", str(tmp_path / "ex6"), "--channels", "/master/state"]) == 2
    err = capsys.readouterr().err
    assert f"--csv {tmp_path / 'ex6'}: cannot write master.state.csv (Is a directory)" in err
    assert len(err.strip().splitlines()) == 1


def test_an_export_never_writes_over_the_recording_it_reads(recording, tmp_path, capsys):
    path, _ = recording
    (tmp_path / "csv").mkdir()
    inside = tmp_path / "csv" / csv_name("/master/state")
    inside.write_bytes(path.read_bytes())
    assert main(["log", "export", str(inside), "--csv", str(tmp_path / "csv"), "--channels", "/master/state"]) == 2
    assert "master.state.csv there is the recording itself" in capsys.readouterr().err
    assert inside.read_bytes() == path.read_bytes()


def test_the_installed_command_has_examples_and_prints_one_json_object(recording):
    path, _ = recording
    for sub in ("info", "plot", "export"):
        help_text = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "log", sub, "--help"],
                                   capture_output=True, text=True, timeout=60, check=True).stdout
        assert "example:" in help_text and "default" in help_text
    done = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "log", "info", str(path), "--json"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and json.loads(done.stdout)["n_messages"] == N * len(CHANNELS)  # all change each cycle


def test_orientation_panels_are_drawn_without_hemisphere_flips(tmp_path):
    from teleop.rt.log_plot import panels_of

    rng = np.random.default_rng(7)
    q = np.cumsum(rng.standard_normal((200, 4)) * 0.01, axis=0) + [1.0, 0.0, 0.0, 0.0]
    q /= np.linalg.norm(q, axis=1)[:, None]
    flipped = q * np.where(rng.random(200) < 0.3, -1.0, 1.0)[:, None]  # a recorder free to pick q or -q
    write_json_channel(tmp_path / "q.mcap", "/tool", [
        {"orientation": {"x": r[1], "y": r[2], "z": r[3], "w": r[0]}} for r in flipped])
    contents, messages = load_all(tmp_path / "q.mcap")
    (panel,) = panels_of(build_table(next(iter(contents.channels.values())), messages), 0)
    drawn = np.column_stack([dict(panel.lines)[k] for k in "wxyz"])
    assert np.all(np.einsum("ij,ij->i", drawn[1:], drawn[:-1]) > 0)  # continuous
    assert np.allclose(np.abs(np.einsum("ij,ij->i", drawn, q)), 1.0)  # the same orientations, sign aside


def test_protobuf_maps_enums_bytes_durations_and_unset_optionals_decode_to_plain_values():
    from google.protobuf import descriptor_pb2, descriptor_pool, duration_pb2, message_factory
    from google.protobuf.descriptor_pb2 import FieldDescriptorProto as F

    from teleop.rt.proto_types import file_descriptor_set

    file = descriptor_pb2.FileDescriptorProto(name="test/drive.proto", package="test", syntax="proto2",
                                              dependency=["google/protobuf/duration.proto"])
    msg = file.message_type.add(name="Drive")
    msg.enum_type.add(name="Mode").value.add(name="IDLE", number=0)
    msg.enum_type[0].value.add(name="TORQUE", number=4)
    entry = msg.nested_type.add(name="GainsEntry")
    entry.options.map_entry = True
    entry.field.add(name="key", number=1, type=F.TYPE_STRING, label=F.LABEL_OPTIONAL)
    entry.field.add(name="value", number=2, type=F.TYPE_DOUBLE, label=F.LABEL_OPTIONAL)
    msg.field.add(name="mode", number=1, type=F.TYPE_ENUM, type_name=".test.Drive.Mode", label=F.LABEL_OPTIONAL)
    msg.field.add(name="gains", number=2, type=F.TYPE_MESSAGE, type_name=".test.Drive.GainsEntry",
                  label=F.LABEL_REPEATED)
    msg.field.add(name="raw", number=3, type=F.TYPE_BYTES, label=F.LABEL_OPTIONAL)
    msg.field.add(name="age", number=4, type=F.TYPE_MESSAGE, type_name=".google.protobuf.Duration",
                  label=F.LABEL_OPTIONAL)
    msg.field.add(name="limit_n", number=5, type=F.TYPE_DOUBLE, label=F.LABEL_OPTIONAL)
    pool = descriptor_pool.DescriptorPool()
    dep = descriptor_pb2.FileDescriptorProto()
    duration_pb2.DESCRIPTOR.CopyToProto(dep)
    pool.Add(dep)
    pool.Add(file)
    Drive = message_factory.GetMessageClass(pool.FindMessageTypeByName("test.Drive"))
    m = Drive(mode=4, raw=b"\x01\xab", limit_n=12.5)
    m.gains["kp"], m.gains["kd"] = 300.0, 2.5
    m.age.seconds, m.age.nanos = 1, 250
    bare = Drive()  # nothing set: optionals empty, the enum and the map at their defaults
    schema = file_descriptor_set(Drive)
    channel = LogChannel(1, "/drive", "protobuf", "test.Drive", "protobuf", None, schema)
    decode = decoder(channel)
    assert decode(m.SerializeToString()) == {"mode": "TORQUE", "gains": {"kd": 2.5, "kp": 300.0}, "raw": "01ab",
                                             "age": {"sec": 1, "nsec": 250}, "limit_n": 12.5}
    assert decode(bare.SerializeToString()) == {"gains": {}}
    table = build_table(channel, [LogMessage(1, k, k, k, d)
                                  for k, d in enumerate([m.SerializeToString(), bare.SerializeToString()])])
    assert table.columns["age_ns"] == [1_000_000_250, None] and table.columns["gains.kp"] == [300.0, None]
    assert table.columns["limit_n"] == [12.5, None] and table.columns["mode"] == ["TORQUE", None]
