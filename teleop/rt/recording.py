"""A CycleRecord to an MCAP file that Foxglove opens and plots, and back.

One message per cycle on every channel (JSON with a JSON Schema each), log and publish time the cycle's time in
integer nanoseconds, sequence the cycle index. Poses use the layout of foxglove.PoseInFrame, so the 3D panel
shows them; everything else is a flat object whose field names carry the unit (`q_rad`, `force_n`).
The record's metadata goes into the MCAP metadata record "/metadata" (each value as JSON text), the record's
shape into "/record".

Values round-trip exactly (floats are written with repr); NaN and +-inf have no JSON form and are written as
null, which reads back as NaN.

Writing builds the JSON text column-wise: each leaf value of a message becomes a list of strings for a block of
cycles, and one %-template per channel joins them, so the per-message cost is one string format and the
MCAP writer's add_message.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from teleop.errors import TeleopError
from teleop.sim_hw.cycle_record import FIELDS, CycleRecord

FORMAT_VERSION = 1
METADATA_NAME = "/metadata"
RECORD_INFO_NAME = "/record"
MASTER_FRAME = "master_base"
SLAVE_FRAME = "slave_base"

_BLOCK_CYCLES = 4096  # cycles formatted at a time: bounds the strings held in memory
_FIELD_BY_NAME = {f.name: f for f in FIELDS}


class RecordingError(TeleopError):
    """A recording cannot be written or read back completely (bad times, missing or extra messages)."""


class _Leaf(NamedTuple):
    """One JSON number/boolean: component `index` of record field `field` (None for a scalar column)."""

    field: str
    index: int | None = None


class _Row(NamedTuple):
    """A JSON array: the whole row of a (n, w) record field."""

    field: str


_TIME = object()  # {"sec", "nsec"} of the cycle's log time
_CYCLE = object()  # the cycle index


def _vec3(field: str, first: int = 0) -> dict:
    return {"x": _Leaf(field, first), "y": _Leaf(field, first + 1), "z": _Leaf(field, first + 2)}


def _pose(p_field: str, quat_field: str, frame: str) -> dict:
    """foxglove.PoseInFrame; our quaternions are [w, x, y, z], Foxglove's orientation {x, y, z, w}."""
    return {"timestamp": _TIME, "frame_id": frame, "pose": {
        "position": _vec3(p_field),
        "orientation": {"x": _Leaf(quat_field, 1), "y": _Leaf(quat_field, 2), "z": _Leaf(quat_field, 3),
                        "w": _Leaf(quat_field, 0)}}}


def _wrench(field: str) -> dict:
    return {"force_n": _vec3(field, 0), "torque_nm": _vec3(field, 3)}


class _Channel(NamedTuple):
    topic: str
    schema_name: str
    layout: dict


CHANNELS: tuple[_Channel, ...] = (
    _Channel("/run/state", "teleop.RunState", {
        "timestamp": _TIME, "cycle": _CYCLE, "t_s": _Leaf("t_s"), "phase": _Leaf("phase"),
        "engaged": _Leaf("engaged")}),
    _Channel("/master/joint_state", "teleop.MasterJointState", {
        "timestamp": _TIME, "q_rad": _Row("master_q_rad"), "q_ref_rad": _Row("master_q_ref_rad"),
        "current_a": _Row("master_current_a")}),
    _Channel("/master/handle_pose", "foxglove.PoseInFrame",
             _pose("master_p_handle_m", "master_quat_handle", MASTER_FRAME)),
    _Channel("/master/ref_pose", "foxglove.PoseInFrame", _pose("master_p_ref_m", "master_quat_ref", MASTER_FRAME)),
    _Channel("/master/wrench", "teleop.MasterWrench", {
        "timestamp": _TIME, "frame_id": MASTER_FRAME, "operator": _wrench("master_wrench_operator"),
        "displayed": _wrench("master_wrench_displayed")}),
    _Channel("/slave/joint_state", "teleop.SlaveJointState", {
        "timestamp": _TIME, "q_rad": _Row("slave_q_rad"), "q_d_rad": _Row("slave_q_d_rad"),
        "current_a": _Row("slave_current_a"), "psi_rad": _Leaf("slave_psi_rad"),
        "psi_desired_rad": _Leaf("slave_psi_desired_rad")}),
    _Channel("/slave/tool_pose", "foxglove.PoseInFrame", _pose("slave_p_tool_m", "slave_quat_tool", SLAVE_FRAME)),
    _Channel("/slave/desired_pose", "foxglove.PoseInFrame",
             _pose("slave_p_desired_m", "slave_quat_desired", SLAVE_FRAME)),
    _Channel("/slave/compliant_pose", "foxglove.PoseInFrame",
             _pose("slave_p_compliant_m", "slave_quat_compliant", SLAVE_FRAME)),
    _Channel("/slave/wrench", "teleop.SlaveWrench", {
        "timestamp": _TIME, "frame_id": SLAVE_FRAME, "measured": _wrench("slave_wrench_measured"),
        "true_contact": _wrench("slave_wrench_true")}),
    _Channel("/link/state", "teleop.LinkState", {
        "timestamp": _TIME, "command_age_cycles": _Leaf("link_command_age_cycles"),
        "feedback_age_cycles": _Leaf("link_feedback_age_cycles"), "lost_command": _Leaf("link_lost_command"),
        "lost_feedback": _Leaf("link_lost_feedback")}),
    _Channel("/environment/state", "teleop.EnvironmentState", {
        "timestamp": _TIME, "in_contact": _Leaf("env_in_contact"), "screw_turns": _Leaf("env_screw_turns")}),
)


# ---- layout -> JSON Schema, %-template, leaf list ----------------------------------------------------------

_TIME_SCHEMA = {"type": "object", "title": "time", "properties": {
    "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}


def _json_type(field: str) -> str:
    kind = np.dtype(_FIELD_BY_NAME[field].dtype).kind
    return {"f": "number", "i": "integer", "b": "boolean"}[kind]


def _schema(node) -> dict:
    if node is _TIME:
        return _TIME_SCHEMA
    if node is _CYCLE:
        return {"type": "integer", "minimum": 0, "description": "cycle index"}
    if isinstance(node, str):
        return {"type": "string"}
    if isinstance(node, _Leaf):
        return {"type": _json_type(node.field), "description": _FIELD_BY_NAME[node.field].doc}
    if isinstance(node, _Row):
        return {"type": "array", "items": {"type": _json_type(node.field)},
                "description": _FIELD_BY_NAME[node.field].doc}
    return {"type": "object", "properties": {k: _schema(v) for k, v in node.items()}}


def _template(node, rec: CycleRecord, leaves: list) -> str:
    """JSON text of `node` with %s for every value; appends the value sources to `leaves` in order."""
    if node is _TIME:
        leaves += ["sec", "nsec"]
        return '{"sec": %s, "nsec": %s}'
    if node is _CYCLE:
        leaves.append("cycle")
        return "%s"
    if isinstance(node, str):
        return json.dumps(node).replace("%", "%%")
    if isinstance(node, _Leaf):
        leaves.append(node)
        return "%s"
    if isinstance(node, _Row):
        (width,) = rec.row_shape(_FIELD_BY_NAME[node.field])
        leaves += [_Leaf(node.field, i) for i in range(width)]
        return "[" + ", ".join(["%s"] * width) + "]"
    return "{" + ", ".join(f"{json.dumps(k)}: {_template(v, rec, leaves)}" for k, v in node.items()) + "}"


# ---- writing ------------------------------------------------------------------------------------------------

def _texts(col: np.ndarray) -> list[str]:
    """JSON text of each value of a 1-D column."""
    kind = col.dtype.kind
    if kind == "b":
        return np.where(col, "true", "false").tolist()
    if kind in "iu":
        return list(map(str, col.tolist()))
    texts = list(map(repr, col.tolist()))  # float repr round-trips exactly and is what json.dumps writes
    for k in np.flatnonzero(~np.isfinite(col)).tolist():
        texts[k] = "null"
    return texts


def _log_times_ns(rec: CycleRecord) -> np.ndarray:
    t = rec.t_s
    bad = np.flatnonzero(~(np.isfinite(t) & (t >= 0.0)))
    if bad.size:
        k = int(bad[0])
        raise RecordingError(f"t_s[{k}] = {t[k]!r}: cycle times must be finite and >= 0 s to be MCAP log times")
    return np.rint(t * 1e9).astype(np.int64)


def _json_metadata(metadata: dict[str, Any]) -> dict[str, str]:
    out = {}
    for key, value in metadata.items():
        try:
            out[str(key)] = json.dumps(value, default=str, allow_nan=False)
        except ValueError as exc:
            raise RecordingError(f"metadata[{key!r}] = {value!r} has no JSON form: {exc}") from None
    return out


@dataclass(frozen=True)
class WriteResult:
    path: Path
    n_cycles: int
    n_messages: int
    size_bytes: int


def write_recording(rec: CycleRecord, path: Path | str) -> WriteResult:
    """Write every cycle of `rec` on every channel to the MCAP file `path` (replaced atomically)."""
    path = Path(path)
    t_ns = _log_times_ns(rec)
    metadata = _json_metadata(rec.metadata)
    tmp = path.with_name(path.name + ".part")  # a crash never leaves a truncated file under the real name
    try:
        n_messages = _write(rec, tmp, t_ns, metadata)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)
    return WriteResult(path, rec.n_cycles, n_messages, path.stat().st_size)


def _write(rec: CycleRecord, tmp: Path, t_ns: np.ndarray, metadata: dict[str, str]) -> int:
    from mcap.writer import Writer

    n = rec.n_cycles
    sec, nsec = np.divmod(t_ns, 1_000_000_000)
    with tmp.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="teleop.rt.recording")
        channel_ids, templates, leaf_lists = [], [], []
        for ch in CHANNELS:
            schema = dict(_schema(ch.layout), title=ch.schema_name)
            schema_id = writer.register_schema(ch.schema_name, "jsonschema", json.dumps(schema).encode())
            channel_ids.append(writer.register_channel(ch.topic, "json", schema_id))
            leaves: list = []
            templates.append(_template(ch.layout, rec, leaves))
            leaf_lists.append(leaves)
        writer.add_metadata(RECORD_INFO_NAME, {
            "format_version": str(FORMAT_VERSION), "n_cycles": str(n),
            "n_master_joints": str(rec.n_master_joints), "n_slave_joints": str(rec.n_slave_joints)})
        writer.add_metadata(METADATA_NAME, metadata)
        add = writer.add_message
        for b0 in range(0, n, _BLOCK_CYCLES):
            b1 = min(b0 + _BLOCK_CYCLES, n)
            common = {"sec": _texts(sec[b0:b1]), "nsec": _texts(nsec[b0:b1]),
                      "cycle": list(map(str, range(b0, b1)))}
            blocks = []
            for template, leaves in zip(templates, leaf_lists):
                cols = [common[leaf] if isinstance(leaf, str) else _texts(_column(rec, leaf)[b0:b1])
                        for leaf in leaves]
                blocks.append([(template % values).encode() for values in zip(*cols)])
            times = t_ns[b0:b1].tolist()
            for i, t in enumerate(times):
                k = b0 + i
                for channel_id, messages in zip(channel_ids, blocks):
                    add(channel_id, t, messages[i], t, k)
        writer.finish()
    return n * len(CHANNELS)


def _column(rec: CycleRecord, leaf: _Leaf) -> np.ndarray:
    col = getattr(rec, leaf.field)
    return col if leaf.index is None else col[:, leaf.index]


# ---- reading ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RecordingSummary:
    """What the file's summary says: cycles recorded, messages per topic, the run's metadata."""

    n_cycles: int
    n_master_joints: int
    n_slave_joints: int
    message_counts: dict[str, int]
    metadata: dict[str, Any]

    @property
    def missing(self) -> dict[str, int]:
        """Topics of CHANNELS whose message count is not n_cycles, with their counts (empty: complete)."""
        return {ch.topic: self.message_counts.get(ch.topic, 0) for ch in CHANNELS
                if self.message_counts.get(ch.topic, 0) != self.n_cycles}


def _summary(reader, path: Path) -> RecordingSummary:
    summary = reader.get_summary()
    if summary is None or summary.statistics is None:
        raise RecordingError(f"{path}: no MCAP summary with statistics (file not finished?)")
    named = {m.name: m.metadata for m in reader.iter_metadata()}
    info = named.get(RECORD_INFO_NAME)
    if info is None or info.get("format_version") != str(FORMAT_VERSION):
        raise RecordingError(f"{path}: not a cycle recording of format {FORMAT_VERSION} "
                             f"(metadata {RECORD_INFO_NAME!r} = {info!r})")
    counts = {summary.channels[cid].topic: c for cid, c in summary.statistics.channel_message_counts.items()}
    metadata = {k: json.loads(v) for k, v in named.get(METADATA_NAME, {}).items()}
    return RecordingSummary(int(info["n_cycles"]), int(info["n_master_joints"]), int(info["n_slave_joints"]),
                            counts, metadata)


def read_summary(path: Path | str) -> RecordingSummary:
    """The summary of a recording without reading its messages."""
    from mcap.reader import make_reader

    path = Path(path)
    with path.open("rb") as stream:
        return _summary(make_reader(stream), path)


def _paths(node, prefix: tuple = ()) -> list[tuple[tuple, _Leaf | _Row]]:
    """(key path, leaf or row) of every value read back into the record."""
    if isinstance(node, (_Leaf, _Row)):
        return [(prefix, node)]
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _paths(v, prefix + (k,))]
    return []


def _get(message: dict, keys: tuple):
    for key in keys:
        message = message[key]
    return message


def read_recording(path: Path | str) -> CycleRecord:
    """The CycleRecord written to `path`; raises RecordingError unless every channel holds every cycle once."""
    from mcap.reader import make_reader

    path = Path(path)
    by_topic = {ch.topic: ch for ch in CHANNELS}
    with path.open("rb") as stream:
        reader = make_reader(stream)
        s = _summary(reader, path)
        if s.missing:
            raise RecordingError(f"{path}: {s.n_cycles} cycles recorded but message counts differ: "
                                 + ", ".join(f"{t} has {c}" for t, c in s.missing.items()))
        rec = CycleRecord(s.n_cycles, n_master_joints=s.n_master_joints, n_slave_joints=s.n_slave_joints,
                          metadata=s.metadata)
        seen = {t: np.zeros(s.n_cycles, dtype=bool) for t in by_topic}
        pending: dict[str, tuple[list, list]] = {t: ([], []) for t in by_topic}
        for _schema_rec, channel, message in reader.iter_messages(topics=list(by_topic), log_time_order=False):
            sequences, payloads = pending[channel.topic]
            sequences.append(message.sequence)
            payloads.append(message.data)
            if len(payloads) == _BLOCK_CYCLES:  # decode in blocks: the file's text is never all in memory
                _fill(rec, by_topic[channel.topic], sequences, payloads, seen[channel.topic], path)
                pending[channel.topic] = ([], [])
    for topic, (sequences, payloads) in pending.items():
        _fill(rec, by_topic[topic], sequences, payloads, seen[topic], path)
        if not seen[topic].all():
            raise RecordingError(f"{path}: {topic} lacks cycle {int(np.flatnonzero(~seen[topic])[0])}")
    return rec


def _fill(rec: CycleRecord, ch: _Channel, sequences: list, payloads: list, seen: np.ndarray, path: Path) -> None:
    """Decode one block of a channel's messages into the cycles their sequence numbers name."""
    if not payloads:
        return
    order = np.asarray(sequences, dtype=np.int64)
    if order.min() < 0 or order.max() >= len(seen) or seen[order].any() or len(np.unique(order)) != len(order):
        raise RecordingError(f"{path}: {ch.topic} holds a cycle twice or one outside 0..{len(seen) - 1}")
    seen[order] = True
    messages = json.loads(b"[" + b",".join(payloads) + b"]")  # one parse: no per-message call cost
    for keys, node in _paths(ch.layout):
        col = getattr(rec, node.field)
        dtype = np.float64 if col.dtype.kind == "f" else None  # float: null -> NaN
        values = np.array([_get(m, keys) for m in messages], dtype=dtype)
        if isinstance(node, _Row) or node.index is None:
            col[order] = values
        else:
            col[order, node.index] = values
