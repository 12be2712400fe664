"""`teleop master --config FILE` and `teleop slave --config FILE`: a side's real-time node (teleop/rt/node.py).

Runs until SIGTERM or SIGINT (or node.duration_s), stops safely, and prints its report: loop lateness, link
round trip and loss, records and cycles, state changes. Exit codes: 0 stopped cleanly, 1 the node went to FAULT
(the report names why) or its hardware did not come up, 2 a bad config or option.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from teleop.errors import HardwareError

EXIT_FAILED = 1

EPILOG = """examples:
  teleop slave --config config/node_slave.toml                  the lab's slave PC (systemd runs this)
  teleop sim-hw slave --config config/demo/hardware/slave_io_board.toml &
  teleop slave --config config/demo/node_slave.toml --duration 10 --json
exit codes: 0 stopped cleanly, 1 a fault (named in the report) or no hardware, 2 a bad config or option"""


def register(sub) -> None:
    import argparse

    for side, robot in (("master", "the ViSHaRD10 haptic device"), ("slave", "the 7-DoF arm")):
        p = sub.add_parser(side, help=f"run the {side} node ({robot}) at its loop rate until SIGTERM",
                           epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("--config", type=Path, required=True, metavar="FILE",
                       help=f"the node file with its [node] table, e.g. config/node_{side}.toml (default: none, required)")
        p.add_argument("--duration", type=float, default=None, metavar="S",
                       help="run S seconds (> 0, at most 1e7), then stop safely (default: node.duration_s, else until "
                            "SIGTERM)")
        p.add_argument("--record", type=Path, default=None, metavar="FILE",
                       help="write the recording to this .mcap file (default: node.recording.folder/file)")
        p.add_argument("--live", default=None, metavar="HOST:PORT",
                       help="serve the recorded channels live to Foxglove on this WebSocket address "
                            "(default: node.recording.live, else off)")
        p.add_argument("--require-rt", action="store_true",
                       help="a real-time setting that cannot be applied is an error, not a warning (default: warn)")
        p.add_argument("--json", action="store_true",
                       help="print the report as exactly one JSON object (default: human-readable); logs go to stderr")
        p.set_defaults(func=run, side=side)


def run(args) -> int:
    from teleop.errors import ConfigError
    from teleop.rt.node import Node
    from teleop.rt.node_config import load_node_setup
    from teleop.rt.realtime import RealtimeSetupError

    setup = load_node_setup(args.config, duration_s=args.duration, live=args.live, require_rt=args.require_rt,
                            recording=args.record)
    if setup.node.side != args.side:
        raise ConfigError(f"{args.config}: node.side = {setup.node.side!r}, but this is `teleop {args.side}`")
    from teleop.rt.output_paths import output_file

    output_file(setup.recording_path, "--record" if args.record is not None else f"{args.config}: node.recording")
    node = Node(setup)
    try:
        report = node.run()
    except RealtimeSetupError as exc:
        print(f"teleop {args.side}: error: {exc} (--require-rt)", file=sys.stderr)
        return 2
    except HardwareError as exc:
        print(f"teleop {args.side}: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    if args.json:
        print(json.dumps(report.as_dict()), flush=True)
    else:
        print(report.text(), flush=True)
    return report.exit_code
