"""`teleop log plot`: a recording's numeric values over time, one panel per group of values, to a PNG.

A group is a vector of one channel (`q_rad[0..9]`, `measured.force_n.{x,y,z}`, `pose.position.{x,y,z}_m`) or a
channel's scalar fields together. Clock and counter columns (log time, sequence, a timestamp, a cycle index:
anything that rises by a constant step) are left out; every panel shares the time axis, in seconds from the
recording's start, and fault and black-box messages are marked on every panel as red vertical lines.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop.rt.log_decode import UndecodableChannel
from teleop.rt.log_info import topic_kind
from teleop.rt.log_table import ChannelTable, build_table
from teleop.rt.mcap_log import LogChannel, LogFileError, load_by_channel, select_channels

MAX_POINTS = 20000  # per line: more points than pixels only slow the drawing
MAX_LEGEND = 12  # lines named in a panel's legend
_INDEX_OR_LEAF = re.compile(r"(\[\d+\])+$")
_UNITS = {"rad": "rad", "deg": "deg", "m": "m", "mm": "mm", "n": "N", "nm": "N m", "a": "A", "v": "V", "s": "s",
          "ms": "ms", "us": "us", "ns": "ns", "hz": "Hz", "cycles": "cycles", "turns": "turns"}


def axis_unit(title: str) -> str:
    """The unit a panel's title names (`... force_n` -> N), or ""."""
    match = re.search(r"_([a-z]+)$", title.split(" ")[-1].rsplit(".", 1)[-1])
    return _UNITS.get(match.group(1), "") if match else ""


@dataclass
class Panel:
    title: str
    t_s: np.ndarray
    lines: list[tuple[str, np.ndarray]]


def _is_counter(values: np.ndarray) -> bool:
    """A clock or counter: finite and rising by one constant step."""
    if len(values) < 3 or not np.all(np.isfinite(values)):
        return False
    d = np.diff(values)
    return bool(d[0] > 0 and np.allclose(d, d[0], rtol=1e-6, atol=0.0))


def _group(name: str) -> tuple[str, str]:
    """(group, label): `q_rad[3]` -> (q_rad, [3]); `measured.force_n.x` -> (measured.force_n, x); `t_s` -> ("", t_s)."""
    if _INDEX_OR_LEAF.search(name):
        base = _INDEX_OR_LEAF.sub("", name)
        return base, name[len(base):]
    head, _, leaf = name.rpartition(".")
    return head, leaf


def panels_of(table: ChannelTable, t0_ns: int) -> list[Panel]:
    """The panels of one channel's table (numeric, non-counter columns only)."""
    t_s = (np.asarray(table.column("log_time_ns"), dtype=np.int64) - t0_ns) / 1e9
    groups: dict[str, list[tuple[str, np.ndarray]]] = {}
    for name in table.names:  # each column's numpy array as the table keeps it: no list is made
        if name in ("log_time_ns", "sequence"):
            continue
        values = table.numeric(name)
        if values is None or _is_counter(values):
            continue
        group, label = _group(name)
        groups.setdefault(group, []).append((label if group else name, values))
    for lines in groups.values():
        _continuous_quaternion(lines)
    topic = table.channel.topic
    return [Panel(f"{topic} {group}".strip() if group else topic, t_s, lines) for group, lines in groups.items()]


def _continuous_quaternion(lines: list[tuple[str, np.ndarray]]) -> None:
    """q and -q are one orientation: a group {x, y, z, w} is drawn with the sign that keeps it continuous, so
    that a recorder's hemisphere flips do not show as jumps of 2."""
    if sorted(label for label, _ in lines) != ["w", "x", "y", "z"]:
        return
    q = np.column_stack([values for _, values in lines])
    flips = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)])
    for i, (label, _) in enumerate(lines):
        lines[i] = (label, q[:, i] * sign)


def _decimate(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    step = max(1, len(t) // MAX_POINTS)
    return t[::step], y[::step]


def plot_log(path: Path | str, out: Path | str, channel_names: list[str] | None = None) -> dict:
    """Draw the chosen channels of the recording `path` into the PNG `out`; returns what was drawn.

    Raises LogFileError for an unreadable file or an unknown channel name (listing those there).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    contents, by_channel, order = load_by_channel(path)  # each channel's messages are dropped once drawn
    chosen = select_channels(contents, channel_names)
    t0_ns = min((min(m.log_time_ns) for m in by_channel.values() if len(m)), default=0)
    events = _marks(contents, by_channel, order, t0_ns)
    panels: list[Panel] = []
    skipped: dict[str, str] = {}
    for channel in chosen:
        reason = _not_plottable(channel, by_channel.get(channel.channel_id))
        if reason:
            skipped[channel.topic] = reason
            continue
        try:
            table = build_table(channel, by_channel.pop(channel.channel_id))
        except UndecodableChannel as exc:
            skipped[channel.topic] = str(exc)
            continue
        channel_panels = panels_of(table, t0_ns)
        if not channel_panels:
            skipped[channel.topic] = "no numeric values that change"
        panels += channel_panels
    out = Path(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogFileError(f"--out {out}: cannot create its folder ({exc.strerror})") from None
    n = max(1, len(panels))
    height_in = 1.1 + 1.9 * n
    fig, axes = plt.subplots(n, 1, figsize=(12, height_in), sharex=True, squeeze=False)
    # a fixed layout: tight_layout measures every tick label of every panel and costs seconds on tall figures
    fig.subplots_adjust(left=0.07, right=0.83, top=1 - 0.6 / height_in, bottom=0.5 / height_in, hspace=0.38)
    for ax, panel in zip(axes[:, 0], panels):
        for label, values in panel.lines:
            ax.plot(*_decimate(panel.t_s, values), linewidth=0.8, label=label)
        for t in events:
            ax.axvline(t, color="red", linewidth=0.8, alpha=0.6)
        ax.set_title(panel.title, fontsize=9, loc="left")
        units = {axis_unit(panel.title)} if axis_unit(panel.title) else {axis_unit(lb) for lb, _ in panel.lines}
        if len(units) == 1 and "" not in units:  # one unit for the whole panel: on the axis
            ax.set_ylabel(f"[{units.pop()}]", fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
        if 1 < len(panel.lines) <= MAX_LEGEND:
            ax.legend(fontsize=7, ncol=1 + len(panel.lines) // 7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    if not panels:
        axes[0, 0].text(0.5, 0.5, "nothing numeric to plot", ha="center", va="center")
    axes[-1, 0].set_xlabel("time since the recording's start [s]")
    fig.suptitle(f"{Path(path).name}" + (f"  (red: {len(events)} fault / black-box messages)" if events else ""),
                 fontsize=10)
    try:
        fig.savefig(out, dpi=100)
    except OSError as exc:
        raise LogFileError(f"--out {out}: cannot write the PNG ({exc.strerror or exc})") from None
    finally:
        plt.close(fig)
    return {"file": str(path), "out": str(out), "channels": [c.topic for c in chosen if c.topic not in skipped],
            "panels": [p.title for p in panels], "skipped": skipped, "fault_marks": len(events)}


def _marks(contents, by_channel: dict, order, t0_ns: int) -> list[float]:
    """The times [s since t0_ns] of every fault and black-box message (by its topic), in file order; `order` is
    every message's channel id in file order (mcap_log.load_by_channel)."""
    marked = [cid for cid, c in contents.channels.items() if topic_kind(c.topic) != "data" and cid in by_channel]
    if not marked:
        return []
    ids = np.frombuffer(order, dtype=np.dtype(f"u{order.itemsize}")) if len(order) else np.zeros(0, np.uint16)
    times = {cid: iter(by_channel[cid].log_time_ns) for cid in marked}
    return [(next(times[cid]) - t0_ns) / 1e9 for cid in ids[np.isin(ids, marked)].tolist()]


def _not_plottable(channel: LogChannel, messages) -> str:
    if not messages:
        return "no messages"
    return ""
