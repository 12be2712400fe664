"""How a command starts the real-time processes it supervises (`teleop demo`, the benchmarks): each in a process
group of its own, so that a terminal's Ctrl-C reaches only the supervisor, which stops them in order (the nodes
first, their safe stop held, then the devices); and each asks the kernel, first thing in its entry point, for
SIGTERM (a node's safe stop) when its supervisor dies, however it dies (PR_SET_PDEATHSIG), so that no SCHED_FIFO
child runs on without it beyond its own stop.

No preexec_fn: code between fork and exec in a process with threads (numpy's BLAS workers) can deadlock. The
supervisor's pid goes to the child in its environment instead, and the child compares it with its parent: a
supervisor that died before the child asked is seen there."""

from __future__ import annotations

import ctypes
import os
import signal

SUPERVISOR_ENV = "TELEOP_SUPERVISOR_PID"
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def supervised(env: dict | None = None) -> dict:
    """Keyword arguments for subprocess.Popen of a `python -m teleop...` child: its own process group, and this
    process's pid for stop_with_supervisor() (env: the child's environment, default this one's)."""
    return {"process_group": 0, "env": {**(os.environ if env is None else env), SUPERVISOR_ENV: str(os.getpid())}}


def stop_with_supervisor() -> bool:
    """In a child started with supervised(), before anything else: SIGTERM to this process when the supervisor
    dies; at once if it has died already. False when not started so (nothing done) or the kernel refused."""
    pid = os.environ.pop(SUPERVISOR_ENV, None)  # not handed on to this process's own children
    if not pid:
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        asked = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) == 0
    except (OSError, AttributeError):  # no C library to call: the supervisor's own clean-up is all there is
        asked = False
    if os.getppid() != int(pid):  # it died before the prctl: nobody would send the signal
        os.kill(os.getpid(), signal.SIGTERM)
    return asked
