"""`teleop diag SUBCOMMAND`: diagnostics of the machine, the buses and the link.

Each diagnostic is a module `teleop/rt/commands/diag_<name>.py` exposing `register(subparsers)`, which adds its
parser under `diag` and sets `func(args) -> int` (the exit code: 0 ok, 1 a check failed, 2 usage or config).
"""

from __future__ import annotations

import importlib

DIAG_COMMANDS = ("bus", "busload", "elbow", "encoders", "jr3", "link", "rt")


def register(sub) -> None:
    p = sub.add_parser("diag", help="diagnostics: " + ", ".join(DIAG_COMMANDS))
    which = p.add_subparsers(dest="diag", required=True, metavar="{" + ",".join(DIAG_COMMANDS) + "}")
    for name in DIAG_COMMANDS:
        importlib.import_module(f"teleop.rt.commands.diag_{name}").register(which)
