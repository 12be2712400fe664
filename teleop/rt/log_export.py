"""`teleop log export --csv DIR`: one CSV file per channel, a row per message, the columns of `log_table`.

File names are the topic with "/" as "." (`/slave/joint_state` -> `slave.joint_state.csv`). Floats are written
with repr (they read back exactly), null as an empty cell, booleans as true/false. Channels whose messages cannot
be decoded (an encoding other than JSON and protobuf, an unusable schema) are skipped and named. The text is
written a column at a time (`csv_cells`): the bytes csv.writer writes for those cells.
"""

from __future__ import annotations

from pathlib import Path

from teleop.rt.csv_cells import write_table
from teleop.rt.log_decode import UndecodableChannel
from teleop.rt.log_table import build_table
from teleop.rt.mcap_log import ChannelMessages, LogFileError, load_by_channel, select_channels
from teleop.rt.output_paths import same_file, shown


def csv_name(topic: str) -> str:
    return (topic.strip("/").replace("/", ".") or "root") + ".csv"


def _write_csv(target: Path, table) -> None:
    """One channel's table to `target`; a file that cannot be written (a folder of that name, a read-only mount,
    a full disk) is a LogFileError naming it."""
    names = table.names
    try:
        with target.open("w", newline="") as f:
            write_table(f, names, [table.column(n) for n in names])
    except OSError as exc:
        raise LogFileError(f"--csv {shown(target.parent)}: cannot write {target.name} "
                           f"({exc.strerror or exc})") from None


def export_csv(path: Path | str, out_dir: Path | str, channel_names: list[str] | None = None) -> dict:
    """Write the chosen channels of `path` to `out_dir`; returns the files written and the channels skipped."""
    contents, by_channel, _ = load_by_channel(path)
    chosen = select_channels(contents, channel_names)
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogFileError(f"--csv {shown(out_dir)}: cannot create the folder ({exc.strerror})") from None
    for channel in chosen:  # before any is written: the recording is never written over
        if same_file(out_dir / csv_name(channel.topic), path):
            raise LogFileError(f"--csv {shown(out_dir)}: {csv_name(channel.topic)} there is the recording itself; "
                               "give another folder")
    files, skipped = [], {}
    for channel in chosen:
        try:
            table = build_table(channel, by_channel.pop(channel.channel_id, ChannelMessages()))  # dropped once written
        except UndecodableChannel as exc:
            skipped[channel.topic] = str(exc)
            continue
        target = out_dir / csv_name(channel.topic)
        _write_csv(target, table)
        files.append({"topic": channel.topic, "path": str(target), "rows": table.n_rows, "columns": len(table.names),
                      "undecodable": table.undecodable})
    return {"file": str(path), "dir": str(out_dir), "files": files, "skipped": skipped,
            "truncated": contents.truncated}
