"""The real-time processes a command supervises: each in a process group of its own (a terminal's Ctrl-C reaches
only the supervisor) and stopped with SIGTERM by the kernel when the supervisor dies, however it dies."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

from teleop.rt.child_process import SUPERVISOR_ENV, supervised

# a supervised child: asks for the signal first thing, reports SIGTERM in a file, else sleeps
CHILD = textwrap.dedent("""
    import signal, sys, time
    from teleop.rt.child_process import stop_with_supervisor
    asked = stop_with_supervisor()
    def term(*_):
        open(sys.argv[1], "w").write("SIGTERM")
        sys.exit(0)
    signal.signal(signal.SIGTERM, term)
    print("ready" if asked else "not asked", flush=True)
    time.sleep(60)
""")
# the supervisor: starts the child, prints the child's pid and what it said, then waits to be killed
SUPERVISOR = textwrap.dedent("""
    import subprocess, sys, time
    from teleop.rt.child_process import supervised
    child = subprocess.Popen([sys.executable, "-c", sys.argv[2], sys.argv[1]], stdout=subprocess.PIPE, text=True,
                             **supervised())
    said = child.stdout.readline().strip()
    print(child.pid, said, flush=True)
    time.sleep(60)
""")


def _gone(pid: int, timeout_s: float) -> bool:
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
    supervisor = subprocess.Popen([sys.executable, "-c", SUPERVISOR, str(flag), CHILD], stdout=subprocess.PIPE,
                                  text=True)
    try:
        pid, said = supervisor.stdout.readline().split()
        child = int(pid)
        assert said == "ready"  # the kernel took the request
        assert os.getpgid(child) == child != os.getpgid(supervisor.pid)  # Ctrl-C at a terminal does not reach it
        supervisor.send_signal(signal.SIGKILL)  # no handler, no finally: only the kernel can tell the child
        supervisor.wait(timeout=10)
        assert _gone(child, 10.0), "the child outlived its supervisor"
        assert flag.read_text() == "SIGTERM"  # a node's safe stop, not a kill
    finally:
        supervisor.kill()


def test_a_child_whose_supervisor_died_before_it_asked_stops_at_once(tmp_path):
    """The supervisor's pid in the environment is not the child's parent (it died, the child was re-parented)."""
    gone = subprocess.Popen(["true"])  # a supervisor that has died (waited for: its pid is no one's parent)
    gone.wait()
    env = dict(os.environ, **{SUPERVISOR_ENV: str(gone.pid)})
    done = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / "got")], env=env, capture_output=True,
                          text=True, timeout=30)
    assert done.returncode == -signal.SIGTERM and done.stdout == ""


def test_supervised_keeps_the_given_environment_and_adds_this_process():
    kwargs = supervised({"A": "1"})
    assert kwargs["env"] == {"A": "1", SUPERVISOR_ENV: str(os.getpid())} and kwargs["process_group"] == 0
    assert supervised()["env"]["PATH"] == os.environ["PATH"]
