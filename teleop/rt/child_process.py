"""How a command starts the real-time processes it supervises (`teleop demo`, the benchmarks): each in a process
group of its own, so that a terminal's Ctrl-C reaches only the supervisor, which stops them in order (the nodes
first, their safe stop held, then the devices), and each told by the kernel to stop (SIGTERM: a node's safe stop)
when the supervisor dies, however it dies (PR_SET_PDEATHSIG): a SCHED_FIFO child never outlives it."""

from __future__ import annotations

import ctypes
import os
import signal

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _libc():
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:  # pragma: no cover - no C library to call: the children just do not get the signal
        return None


_LIBC = _libc()


def supervised() -> dict:
    """Keyword arguments for subprocess.Popen: the child in its own process group, SIGTERM to it when this process
    dies. Call it in the process that will supervise the child (its pid is the one watched)."""
    parent = os.getpid()

    def in_child() -> None:  # between fork and exec: async-signal-safe calls only
        if _LIBC is not None:
            _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent:  # the supervisor died before the prctl: stop at once
            os.kill(os.getpid(), signal.SIGTERM)

    return {"process_group": 0, "preexec_fn": in_child}
