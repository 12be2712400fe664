"""The real-time processes a command supervises: each in a process group of its own (a terminal's Ctrl-C reaches
only the supervisor) and stopped with SIGTERM by the kernel when the supervisor dies, however it dies."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

# the supervisor: starts a child that reports SIGTERM in a file, prints the child's pid, then waits to be killed
SUPERVISOR = textwrap.dedent("""
    import subprocess, sys, time
    from teleop.rt.child_process import supervised
    child = subprocess.Popen([sys.executable, "-c", '''
    import signal, sys, time
    def term(*_):
        open(sys.argv[1], "w").write("SIGTERM")
        sys.exit(0)
    signal.signal(signal.SIGTERM, term)
    print("ready", flush=True)
    time.sleep(60)
    ''', sys.argv[1]], stdout=subprocess.PIPE, text=True, **supervised())
    child.stdout.readline()
    print(child.pid, flush=True)
    time.sleep(60)
""")


def _wait_gone(pid: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/status") as f:
                if "zombie" in f.read():
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


def test_a_supervised_child_has_its_own_group_and_gets_sigterm_when_its_supervisor_is_killed(tmp_path):
    flag = tmp_path / "got"
    supervisor = subprocess.Popen([sys.executable, "-c", SUPERVISOR, str(flag)], stdout=subprocess.PIPE, text=True)
    try:
        child = int(supervisor.stdout.readline())
        assert os.getpgid(child) == child != os.getpgid(supervisor.pid)  # Ctrl-C at a terminal does not reach it
        supervisor.send_signal(signal.SIGKILL)  # no handler, no finally: only the kernel can tell the child
        supervisor.wait(timeout=10)
        assert _wait_gone(child, 10.0), "the child outlived its supervisor"
        assert flag.read_text() == "SIGTERM"  # a node's safe stop, not a kill
    finally:
        supervisor.kill()
