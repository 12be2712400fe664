"""A command that a signal ended (after its own clean-up: the report written, the children stopped) ends the
process by that same signal once the command has returned, so that a shell running it in a script or a loop
stops there too, as for any program Ctrl-C ended (the status the shell shows is 128 + the signal's number either
way). Its own module: `python -m teleop.rt.cli` runs the CLI as __main__, a second copy of teleop.rt.cli."""

from __future__ import annotations

import os
import signal
import sys

_ended_by: list[int] = []


def ended_by_signal(signum: int) -> None:
    """Say that `signum` ended the command; die_if_ended() then ends the process by it."""
    _ended_by[:] = [int(signum)]


def exit_code(code: int, signum: int | None) -> int:
    """A command's exit code: `code` (nonzero: what failed), else 128 + signum when a signal ended it (which
    die_if_ended() then ends the process by); `code` as it is without one."""
    if signum is None:
        return code
    ended_by_signal(signum)
    return code or 128 + int(signum)


def clear() -> None:
    _ended_by.clear()


def die_if_ended() -> None:
    """End this process by the signal a command said ended it, if one did (else return)."""
    if not _ended_by:
        return
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed terminal or pipe
            pass
    signal.signal(_ended_by[0], signal.SIG_DFL)
    os.kill(os.getpid(), _ended_by[0])
