"""`teleop log info|plot|export FILE.mcap`: look into a recording (any MCAP file; JSON and protobuf
channels are decoded from the schemas stored in the file, others are counted and named).

Exit codes: 0 ok; 1 `log info` found a problem in the recording (gaps, incomplete channels or file, faults);
2 a missing or unreadable file, an unknown channel name or a bad option.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

EXIT_CHECK_FAILED = 1

_INFO_EXAMPLE = """example:
  teleop log info runs/free-space/recording.mcap
  teleop log info runs/free-space/recording.mcap --json | jq .gaps

exit 0: no gaps, every channel complete, no faults; 1: the recording shows a problem (gaps, an incomplete
channel or file, faults: listed); 2: no such file or not an MCAP file."""
_PLOT_EXAMPLE = """example:
  teleop log plot runs/exploration/recording.mcap --channels /slave/wrench /master/wrench --out wrench.png"""
_EXPORT_EXAMPLE = """example:
  teleop log export runs/screwing/recording.mcap --csv runs/screwing/csv
  python -c "import pandas; print(pandas.read_csv('runs/screwing/csv/slave.wrench.csv').describe())\""""


def register(sub) -> None:
    p = sub.add_parser("log", help="recordings: info, plot, export")
    which = p.add_subparsers(dest="log", required=True, metavar="{info,plot,export}")
    fmt = argparse.RawDescriptionHelpFormatter
    i = which.add_parser("info", help="channels, message counts, duration, gaps, faults and black boxes",
                         epilog=_INFO_EXAMPLE, formatter_class=fmt)
    i.add_argument("file", type=Path, metavar="FILE.mcap", help="the recording")
    i.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    pl = which.add_parser("plot", help="numeric values over time, one panel per vector, to a PNG",
                          epilog=_PLOT_EXAMPLE, formatter_class=fmt)
    pl.add_argument("file", type=Path, metavar="FILE.mcap", help="the recording")
    pl.add_argument("--channels", nargs="+", metavar="TOPIC", default=None,
                    help="topics to draw, space or comma separated (default: every channel)")
    pl.add_argument("--out", type=Path, default=None,
                    help="the PNG to write, never the recording itself (default: FILE.png beside FILE.mcap)")
    pl.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    e = which.add_parser("export", help="one CSV per channel, flattened fields, units in the column names",
                         epilog=_EXPORT_EXAMPLE, formatter_class=fmt)
    e.add_argument("file", type=Path, metavar="FILE.mcap", help="the recording")
    e.add_argument("--csv", type=Path, required=True, metavar="DIR", help="folder for the CSV files, created if missing (required: no default)")
    e.add_argument("--channels", nargs="+", metavar="TOPIC", default=None,
                   help="topics to export, space or comma separated (default: every channel)")
    e.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    p.set_defaults(func=run)


def run(args) -> int:
    return {"info": _info, "plot": _plot, "export": _export}[args.log](args)


def _info(args) -> int:
    from teleop.rt.log_info import log_info
    from teleop.rt.log_info_text import info_text

    report = log_info(args.file)
    print(json.dumps(report) if args.json else info_text(report))
    return 0 if report["ok"] else EXIT_CHECK_FAILED


def _plot_out(args) -> Path:
    """Where the figure goes: --out, else FILE with the suffix .png; never over the recording itself (a default
    that would be, for a recording named like a figure, is refused rather than renamed: the figure stays where
    it is looked for)."""
    from teleop.errors import ConfigError
    from teleop.rt.output_paths import not_an_input, output_figure, same_file

    if args.out is None and same_file(args.file.with_suffix(".png"), args.file):
        raise ConfigError(f"{args.file}: the default --out (FILE with the suffix .png) is the recording itself; "
                          "give --out with another file")
    out, option = (args.out, "--out") if args.out is not None else (args.file.with_suffix(".png"), "--out (default)")
    not_an_input(out, option, {"the recording": args.file})
    return output_figure(out, option)


def _plot(args) -> int:
    from teleop.rt.log_plot import plot_log

    result = plot_log(args.file, _plot_out(args), args.channels)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"wrote {result['out']}: {len(result['panels'])} panels from {len(result['channels'])} channels"
          + (f", {result['fault_marks']} fault / black-box marks" if result["fault_marks"] else ""))
    for topic, why in result["skipped"].items():
        print(f"  skipped {topic}: {why}")
    return 0


def _export(args) -> int:
    from teleop.rt.log_export import export_csv

    result = export_csv(args.file, args.csv, args.channels)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"wrote {len(result['files'])} CSV files to {result['dir']}/ (a row per message, a column per value):")
    for f in result["files"]:
        print(f"  {Path(f['path']).name:32s} {f['rows']:8d} rows {f['columns']:4d} columns"
              + (f"  ({f['undecodable']} messages that do not decode, left out)" if f["undecodable"] else ""))
    for topic, why in result["skipped"].items():
        print(f"  skipped {topic}: {why}")
    if result["truncated"]:
        print(f"  note: {result['truncated']}; the rows are the messages up to there")
    return 0
