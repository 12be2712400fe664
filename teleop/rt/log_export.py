"""`teleop log export --csv DIR`: one CSV file per channel, a row per message, the columns of `log_table`.

File names are the topic with "/" as "." (`/slave/joint_state` -> `slave.joint_state.csv`). Floats are written
with repr (they read back exactly), null as an empty cell, booleans as true/false. Channels whose messages cannot
be decoded (an encoding other than JSON and protobuf, an unusable schema) are skipped and named.
"""

from __future__ import annotations

import csv
from pathlib import Path

from teleop.rt.log_decode import UndecodableChannel
from teleop.rt.log_table import build_table
from teleop.rt.mcap_log import LogFileError, load_all, messages_by_channel, select_channels


def csv_name(topic: str) -> str:
    return (topic.strip("/").replace("/", ".") or "root") + ".csv"


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def export_csv(path: Path | str, out_dir: Path | str, channel_names: list[str] | None = None) -> dict:
    """Write the chosen channels of `path` to `out_dir`; returns the files written and the channels skipped."""
    contents, messages = load_all(path)
    chosen = select_channels(contents, channel_names)
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogFileError(f"--csv {out_dir}: cannot create the folder ({exc.strerror})") from None
    by_channel = messages_by_channel(messages)
    del messages
    files, skipped = [], {}
    for channel in chosen:
        try:
            table = build_table(channel, by_channel.pop(channel.channel_id, []))  # dropped once written
        except UndecodableChannel as exc:
            skipped[channel.topic] = str(exc)
            continue
        target = out_dir / csv_name(channel.topic)
        names = list(table.columns)
        columns = [table.columns[n] for n in names]
        with target.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(names)
            writer.writerows([_cell(v) for v in row] for row in zip(*columns))
        files.append({"topic": channel.topic, "path": str(target), "rows": table.n_rows, "columns": len(names),
                      "undecodable": table.undecodable})
    return {"file": str(path), "dir": str(out_dir), "files": files, "skipped": skipped,
            "truncated": contents.truncated}
