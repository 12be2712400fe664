"""`teleop diag ...`: diagnostics of the hardware and its configuration, one module per check.

Each entry of DIAG_COMMANDS is a module `teleop/rt/commands/diag_<name>.py` exposing register(subparsers).
"""

from __future__ import annotations

import importlib

DIAG_COMMANDS = ("busload",)


def register(sub) -> None:
    p = sub.add_parser("diag", help="diagnostics: " + ", ".join(DIAG_COMMANDS))
    which = p.add_subparsers(dest="diag", metavar="CHECK", required=True)
    for name in DIAG_COMMANDS:
        importlib.import_module(f"teleop.rt.commands.diag_{name}").register(which)
