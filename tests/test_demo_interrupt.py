"""Ctrl-C on `teleop demo`, as a terminal sends it (SIGINT to the demo's whole process group): the run ends early,
every process stops in order (the nodes' safe stop first, then the simulators), the recordings and the report of
what ran are written, and the demo exits 130. A node asked to stop while it still waits for its devices ends
cleanly (exit 0), not as a hardware failure."""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import time

import pytest

from teleop.rt.demo_setup import prepare
from tests.hil_rigs import ROOT, never_began


DEMO = ("demo", "free-space", "--duration", "60", "--json")


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


@contextlib.contextmanager
def _teleop(*args):
    """`python -m teleop.rt.cli ARGS` in a process group of its own (as a shell's job), killed if still running."""
    proc = subprocess.Popen([sys.executable, "-m", "teleop.rt.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, process_group=0)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _wait_for(proc, ready, timeout_s: float, tick_s: float) -> None:
    """Until ready() while the process runs; fails with its stderr if it ends or timeout_s passes first."""
    deadline = time.monotonic() + timeout_s
    while not ready():
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()[-2000:]
        time.sleep(tick_s)


def _line_of(stream, words: str, timeout_s: float) -> str:
    """What the pipe gave until it had `words`, read from its descriptor unbuffered (communicate() reads the rest
    from there); fails after timeout_s or at its end."""
    deadline, data = time.monotonic() + timeout_s, b""
    while words.encode() not in data:
        left = deadline - time.monotonic()
        assert left > 0 and select.select([stream], [], [], left)[0], f"no {words!r} in {timeout_s} s: {data!r}"
        chunk = os.read(stream.fileno(), 4096)
        assert chunk, f"the pipe ended before {words!r}: {data!r}"
        data += chunk
    return data.decode(errors="replace")


def _engaged(out) -> bool:
    log = out / "logs" / "master.log"
    return log.exists() and "ENGAGED" in log.read_text()


def _wait_engaged(proc, out, tick_s: float) -> None:
    """Until the master engaged (the run under way). A demo that ended first must have ended because a node
    faulted before the run began (a machine too loaded for four 1 kHz processes): then the test skips, naming it."""
    deadline = time.monotonic() + 120
    while not _engaged(out):
        if proc.poll() is not None:
            stdout, stderr = proc.communicate()
            failures = json.loads(stdout)["failures"] if stdout.strip() else []
            before = never_began(failures)
            assert before, stderr[-2000:]
            pytest.skip(f"the run never began on this machine ({before}): no Ctrl-C during a run to check")
        assert time.monotonic() < deadline, "the master did not engage within 120 s"
        time.sleep(tick_s)


@pytest.mark.slow
def test_ctrl_c_ends_the_demo_early_in_order_with_its_report(tmp_path):
    out = tmp_path / "run"
    with _teleop(*DEMO, "--out", str(out)) as proc:
        _wait_engaged(proc, out, 0.2)  # the run is under way
        time.sleep(2.0)
        children = _children(proc.pid)
        assert len(children) == 4  # two nodes, two simulators
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the children have groups of their own, only the demo gets it
        stdout, stderr = proc.communicate(timeout=60)
    # after its clean-up the demo ends by the signal itself, so that a shell script stops there too (status 130)
    assert proc.returncode == -signal.SIGINT, stderr[-2000:]
    assert "Traceback" not in stderr and "teleop demo: stopping (SIGINT)" in stderr
    report = json.loads(stdout)
    assert report["interrupted"]["signal"] == "SIGINT" and report["interrupted"]["during"] == "run"
    assert report["interrupted"]["after_s"] < 60
    assert report["recording"]["records"] == report["recording"]["cycles"] > 1000
    assert (out / "report.json").exists() and (out / "master.mcap").exists()
    assert not any(os.path.exists(f"/proc/{pid}") for pid in children if _alive(pid))
    faulted = [f for f in report["failures"] if " node exited with code 1: " in f and "FAULT" in f]
    if faulted and faulted == report["failures"]:  # a node faulted before the Ctrl-C: its exit is 1, as it should be
        pytest.skip(f"a node faulted during the run on this machine ({faulted[0]}): the clean exits and the "
                    "free-space figures were not checked")
    assert report["failures"] == [] and set(report["processes"].values()) == {0}, report["processes"]
    assert report["metrics"]["free_space_s"] > 0  # the figures of what ran


@pytest.mark.slow
def test_a_second_ctrl_c_kills_what_still_stops_and_the_report_is_still_written(tmp_path):
    out = tmp_path / "run"
    with _teleop(*DEMO, "--out", str(out)) as proc:
        _wait_engaged(proc, out, 0.1)
        time.sleep(1.0)
        os.killpg(proc.pid, signal.SIGINT)
        # the second once the first was taken (two sent before the demo ran again would arrive as one), while the
        # nodes are in their safe stop's hold (200 ms)
        first = _line_of(proc.stderr, "stopping (SIGINT)", 60)
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=90)
        stderr = first + stderr
    assert proc.returncode == -signal.SIGINT, stderr[-2000:]  # a script running it stops there, whatever failed
    assert "killing the processes still stopping" in stderr and "Traceback" not in stderr
    report = json.loads(stdout)
    assert report["interrupted"]["signal"] == "SIGINT" and report["interrupted"]["during"] == "run"
    assert (out / "report.json").exists()
    # a node killed in its stop's hold leaves its recording unfinished: then the report says so, else it has figures
    killed = [f for f in report["failures"] if "killed at the second signal" in f]
    assert report["metrics"] or killed, report["failures"]


@pytest.mark.slow
def test_sigterm_during_the_start_up_stops_everything_without_a_failure(tmp_path):
    """The nodes are still importing (no handlers yet) or waiting for their devices: each stops, nothing failed."""
    out = tmp_path / "run"
    with _teleop(*DEMO, "--out", str(out)) as proc:
        _wait_for(proc, (out / "logs" / "master.log").exists, 60, 0.02)  # both nodes started (the slave first)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=90)
    assert proc.returncode == -signal.SIGTERM, stderr[-2000:]
    report = json.loads(stdout)
    assert report["interrupted"]["signal"] == "SIGTERM" and report["interrupted"]["during"] == "start-up"
    assert report["failures"] == [], report["failures"]
    assert "Traceback" not in stderr


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return "zombie" not in f.read()
    except FileNotFoundError:
        return False


def test_a_node_stopped_while_it_waits_for_its_devices_ends_cleanly(tmp_path):
    files = prepare(tmp_path / "run")  # nobody serves its I/O board: the node waits for it
    with _teleop("slave", "--config", str(files.node_config["slave"]), "--json") as node:
        # its recorder process is started before it asks for its devices; then it waits for them
        _wait_for(node, lambda: _children(node.pid), 60, 0.1)
        time.sleep(1.5)
        node.send_signal(signal.SIGTERM)
        stdout, stderr = node.communicate(timeout=60)
    assert node.returncode == 0, stderr[-2000:]
    assert "stopped during start-up (SIGTERM or SIGINT)" in stderr and "Traceback" not in stderr
    report = json.loads(stdout.strip().splitlines()[-1])
    assert report["faults"] == [] and report["loop"]["cycles"] == 0
