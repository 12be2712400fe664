"""The scenario metrics of a real-time demo run from its two recordings and the simulators' ground truth.

The metrics are the simulation's (teleop.sim_hw.metrics.summarize) and the plots too (teleop.rt.sim_plots):
this module only builds their input, a CycleRecord on the slave node's cycles, from what the nodes recorded
(their cores' channels, MCAP) and what only the simulators know (truth_*.npz: the true contact wrench, contact,
screw turns).

Time base: the four processes run on one machine and stamp with one CLOCK_MONOTONIC. Row k is the slave's
record k (time t_k): the master's columns come from the master's newest record at or before t_k, the truth's
from the slave simulator's newest plant period that started at or before t_k. Slave records before the
master's first record are left out (the start-up, when there is no operator signal yet).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from teleop.sim_hw.cycle_record import PHASE_CONTACT, PHASE_FREE_SPACE, CycleRecord

# CycleRecord field <- (recording side, topic, [field names whose values are concatenated in order])
FROM_RECORDINGS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "slave_q_rad": ("slave", "/slave/joint_state", ("q_rad",)),
    "slave_current_a": ("slave", "/slave/joint_state", ("current_a",)),
    "slave_q_d_rad": ("slave", "/slave/reference", ("q_d_rad",)),
    "slave_p_tool_m": ("slave", "/slave/tool", ("p_m",)),
    "slave_quat_tool": ("slave", "/slave/tool", ("quat",)),
    "slave_psi_rad": ("slave", "/slave/tool", ("psi_rad",)),
    "slave_p_desired_m": ("slave", "/slave/desired", ("p_m",)),
    "slave_quat_desired": ("slave", "/slave/desired", ("quat",)),
    "slave_psi_desired_rad": ("slave", "/slave/desired", ("psi_rad",)),
    "slave_p_compliant_m": ("slave", "/slave/compliant", ("p_m",)),
    "slave_quat_compliant": ("slave", "/slave/compliant", ("quat",)),
    "slave_wrench_measured": ("slave", "/slave/wrench", ("force_n", "torque_nm")),
    "link_command_age_cycles": ("slave", "/slave/link_loss", ("age_cycles",)),
    "engaged": ("slave", "/slave/state", ("engaged",)),
    "master_q_rad": ("master", "/master/joint_state", ("q_rad",)),
    "master_current_a": ("master", "/master/joint_state", ("current_a",)),
    "master_q_ref_rad": ("master", "/master/reference", ("q_ref_rad",)),
    "master_p_ref_m": ("master", "/master/reference", ("p_ref_m",)),
    "master_quat_ref": ("master", "/master/reference", ("quat_ref",)),
    "master_p_handle_m": ("master", "/master/handle", ("p_m",)),
    "master_quat_handle": ("master", "/master/handle", ("quat",)),
    "master_wrench_operator": ("master", "/master/wrench", ("force_n", "torque_nm")),
    "master_wrench_displayed": ("master", "/master/displayed", ("wrench_n",)),
    "link_feedback_age_cycles": ("master", "/master/link_loss", ("age_cycles",)),
}


def read_channels(path: Path | str, topics: set[str]) -> dict[str, dict[str, np.ndarray]]:
    """{topic: {"log_time_ns": (n,) int64, field: (n,) or (n, w)}} of the given topics of a node recording.
    A topic the file lacks is left out.

    The wanted channels' messages are taken straight from the file's chunks (teleop.rt.mcap_scan) and decoded a
    channel at a time into columns (teleop.rt.log_columns); a file or a channel those do not read is read and
    decoded message by message (read_log, log_decode), with the same result."""
    from teleop.rt.mcap_scan import scan_topics

    scanned = scan_topics(path, topics)
    if scanned is None:
        return _read_channels_by_message(path, topics)
    contents, found = scanned
    out = {}
    for cid, (times, data) in found.items():
        if data:
            columns = _channel_columns(contents.channels[cid], times, data)
            if columns is not None:
                out[contents.channels[cid].topic] = columns
    return out


_HEADER_FIELDS = ("timestamp", "cycle")


def _channel_columns(channel, times: list[int], data: list[bytes]) -> dict[str, np.ndarray] | None:
    """One channel's columns from its messages' log times and data (None: no message decodes to an object)."""
    from teleop.rt.log_columns import decode_columns

    decoded = decode_columns(channel, data)
    if decoded is not None and not any(isinstance(c, dict) for name, c in decoded.items()
                                       if name not in _HEADER_FIELDS):
        columns = {"log_time_ns": np.array(times, dtype=np.int64)}
        columns.update((name, np.asarray(c, dtype=float)) for name, c in decoded.items() if name not in _HEADER_FIELDS)
        return columns
    from teleop.rt.log_decode import decoder

    decode = decoder(channel)
    rows, kept = [], []
    for t, d in zip(times, data):
        value = decode(d)
        if isinstance(value, dict):
            rows.append(value)
            kept.append(t)
    return _stacked(rows, kept) if rows else None


def _stacked(values: list[dict], times: list[int]) -> dict[str, np.ndarray]:
    columns = {"log_time_ns": np.array(times, dtype=np.int64)}
    for name in values[0]:
        if name in _HEADER_FIELDS:
            continue
        columns[name] = np.array([v[name] for v in values], dtype=float)
    return columns


def _read_channels_by_message(path: Path | str, topics: set[str]) -> dict[str, dict[str, np.ndarray]]:
    """read_channels of a file mcap_scan does not read: message by message through read_log."""
    from teleop.rt.log_decode import decoder
    from teleop.rt.mcap_log import LogContents, read_log

    contents = LogContents()
    rows: dict[int, list] = {}
    times: dict[int, list] = {}
    decoders: dict[int, object] = {}
    for m in read_log(path, contents):
        ch = contents.channels[m.channel_id]
        if ch.topic not in topics:
            continue
        decode = decoders.get(m.channel_id)
        if decode is None:
            decode = decoders[m.channel_id] = decoder(ch)
        value = decode(m.data)
        if isinstance(value, dict):
            rows.setdefault(m.channel_id, []).append(value)
            times.setdefault(m.channel_id, []).append(m.log_time_ns)
    return {contents.channels[cid].topic: _stacked(values, times[cid]) for cid, values in rows.items()}


def _newest_at_or_before(t_source: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """Index into t_source (sorted) of the newest time <= each t_query (-1 where there is none)."""
    return np.searchsorted(t_source, t_query, side="right") - 1


def build_cycle_record(recordings: dict[str, Path], truth_slave: Path, metadata: dict) -> CycleRecord:
    """The CycleRecord of a demo run (see the module docstring)."""
    from teleop.sim_hw import ground_truth

    wanted = {"master": set(), "slave": set()}
    for side, topic, _ in FROM_RECORDINGS.values():
        wanted[side].add(topic)
    wanted["slave"].add("/slave/joint_state")
    channels = {side: read_channels(recordings[side], topics) for side, topics in wanted.items()}
    missing = [f"{side} {t}" for side, topics in wanted.items() for t in sorted(topics) if t not in channels[side]]
    if missing:
        raise ValueError(f"the recordings lack the channels {', '.join(missing)}")
    t_slave = channels["slave"]["/slave/joint_state"]["log_time_ns"]
    t_master = channels["master"]["/master/joint_state"]["log_time_ns"]
    rows = np.flatnonzero(t_slave >= t_master[0]) if t_master.size else np.zeros(0, dtype=np.int64)
    t_rows = t_slave[rows]
    n_m = channels["master"]["/master/joint_state"]["q_rad"].shape[1]
    n_s = channels["slave"]["/slave/joint_state"]["q_rad"].shape[1]
    rec = CycleRecord(len(rows), n_master_joints=n_m, n_slave_joints=n_s, metadata=metadata)
    for name, (side, topic, fields) in FROM_RECORDINGS.items():
        ch = channels[side][topic]
        idx = _newest_at_or_before(ch["log_time_ns"], t_rows)  # the slave's own: the same cycle
        parts = [ch[f].reshape(len(ch[f]), -1)[idx] for f in fields]
        value = np.concatenate(parts, axis=1) if len(parts) > 1 else parts[0]
        column = getattr(rec, name)
        column[...] = value.reshape(column.shape)
    truth = ground_truth.load(truth_slave)
    k = np.clip(_newest_at_or_before(truth["t_ns"], t_rows), 0, None)
    rec.slave_wrench_true[...] = truth["wrench_true"][k]
    rec.env_in_contact[...] = truth["in_contact"][k] > 0.5
    rec.env_screw_turns[...] = truth["screw_turns"][k]
    rec.phase[...] = np.where(rec.env_in_contact, PHASE_CONTACT, PHASE_FREE_SPACE)
    rec.t_s[...] = (t_rows - t_rows[0]) * 1e-9 if len(t_rows) else 0.0
    rec.metadata["t0_ns"] = int(t_rows[0]) if len(t_rows) else 0  # row k's time: t0_ns + t_s[k] (CLOCK_MONOTONIC)
    return rec
