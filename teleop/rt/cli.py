"""`teleop`: one command line with a subcommand per job. Human-readable by default, `--json` for machines.

Each subcommand lives in `teleop/rt/commands/<name>.py` and exposes `register(subparsers)`, which adds its
parser and sets `func(args) -> int` (the exit code). Modules are imported only when the command line is
built, so a slow import (Pinocchio, matplotlib) costs only the commands that use it.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys

from teleop.errors import TeleopError
from teleop.rt import signal_exit
from teleop.rt.child_process import stop_with_supervisor

COMMANDS = ("analyze", "bench", "config", "demo", "diag", "link_proxy", "log", "node", "sim", "sim_hw", "stability_map",
            "video")

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell's convention


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("teleop")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="teleop", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"teleop {_version()}",
                        help="print the installed version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(f"teleop.rt.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    stop_with_supervisor()  # a child of `teleop demo` or a benchmark: stop when it dies (teleop/rt/child_process.py)
    signal_exit.clear()
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:  # the reader (`| head`) has gone: not an error of this command
        sys.stderr.close()
        return 0
    except TeleopError as exc:
        # a bad config, model or input: one clear line, no traceback
        print(f"teleop {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:  # Ctrl-C: the command's own clean-up (finally blocks, its children) has run
        print(f"teleop {args.command}: interrupted (Ctrl-C)", file=sys.stderr)
        signal_exit.ended_by_signal(signal.SIGINT)
        return EXIT_INTERRUPTED


def entry() -> None:
    """The `teleop` console script and `python -m teleop.rt.cli`: a command a signal ended ends the process by it
    (teleop/rt/signal_exit.py)."""
    code = main()
    signal_exit.die_if_ended()
    sys.exit(code)


if __name__ == "__main__":
    entry()
