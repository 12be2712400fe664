"""Shared fixtures of the test suite, the `slow` marker, and a guard that fails any test which leaves a child
process or a bound socket behind.

- `slow` marks the tests that simulate whole seconds of the system (the lockstep scenarios) or run a million
  steps; `make test` runs everything, `make test-quick` (`pytest -m "not slow"`) the rest.
- The leak guard compares this process's children (/proc/<pid>/task/*/children) and its sockets that are bound
  to an address (its socket fds, looked up in /proc/net/{tcp,tcp6,udp,udp6} and in /proc/net/unix for named
  AF_UNIX sockets) before and after each test. Listing the fds is cheap (tens of microseconds); the /proc/net
  tables are read only when a new socket fd is found. A child that is still exiting gets a short grace before
  it counts; a leaked child is killed after the report, so one leak does not cascade into the next tests.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "tests" / "models"
CHILD_EXIT_GRACE_S = 2.0  # a child may still be exiting (after a kill) when the test returns


# --- shared helpers, as fixtures ---------------------------------------------------------------------------


def _analytic_step_response(m, d, k, u, t):
    """x(t) of m x'' + d x' + k x = u from rest, any damping (k > 0)."""
    wn = np.sqrt(k / m)
    zeta = d / (2 * np.sqrt(k * m))
    x_inf = u / k
    if zeta < 1:
        wd = wn * np.sqrt(1 - zeta**2)
        return x_inf * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))
    if zeta > 1:
        s1 = -wn * (zeta - np.sqrt(zeta**2 - 1))
        s2 = -wn * (zeta + np.sqrt(zeta**2 - 1))
        return x_inf * (1 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2))
    return x_inf * (1 - np.exp(-wn * t) * (1 + wn * t))


@pytest.fixture(scope="session")
def analytic_step_response():
    """x(t) of m x'' + d x' + k x = u from rest: the function (m, d, k, u, t) -> x."""
    return _analytic_step_response


def _load_robot(name: str):
    """A fresh RobotModel (tests may change its gravity) and its home configuration."""
    from teleop.controllers.models import master_model, slave_model
    from teleop.controllers.vishard10_kinematics import ViSHaRD10Kinematics
    from teleop.rt.config import load_master_config, load_slave_config

    if name == "vishard10":
        robot = master_model(load_master_config(ROOT / "config" / "master.toml"))
        return robot, ViSHaRD10Kinematics(robot).home_q()
    path = {"srs7": ROOT / "config" / "slave.toml", "iiwa_like7": MODELS / "iiwa_like7.toml"}[name]
    cfg = load_slave_config(path)
    return slave_model(cfg), np.array(cfg.robot.home_q_rad)


@pytest.fixture(scope="session")
def load_robot():
    """The function name -> (RobotModel, home q) for 'srs7', 'iiwa_like7' and 'vishard10'."""
    return _load_robot


@pytest.fixture(scope="session")
def free_plant_params():
    """Plant parameters without friction and end stops (energy and kinematics tests)."""
    from teleop.sim_hw.robot_plant import PlantParams

    return PlantParams(friction=False, end_stops=False)


# --- the leak guard ----------------------------------------------------------------------------------------


def _children() -> set[int]:
    pid = os.getpid()
    out: set[int] = set()
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tasks:
        try:
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                out.update(int(c) for c in f.read().split())
        except OSError:
            continue
    return out


def _socket_inodes() -> set[int]:
    out = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            out.add(int(target[8:-1]))
    return out


def _bound(inodes: set[int]) -> list[str]:
    """'proto address' of each socket in `inodes` that is bound (inet: any entry; unix: a named one)."""
    found = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        try:
            with open(f"/proc/net/{proto}") as f:
                rows = f.read().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            cols = row.split()
            if len(cols) > 9 and int(cols[9]) in inodes:
                found.append(f"{proto} {cols[1]}")
    try:
        with open("/proc/net/unix") as f:
            for row in f.read().splitlines()[1:]:
                cols = row.split()
                if len(cols) >= 8 and int(cols[6]) in inodes:
                    found.append(f"unix {cols[7]}")
    except OSError:
        pass
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.fixture(autouse=True)
def no_leaked_children_or_sockets(request):
    children_before, sockets_before = _children(), _socket_inodes()
    yield
    new_children = _children() - children_before
    deadline = time.monotonic() + CHILD_EXIT_GRACE_S
    while new_children and time.monotonic() < deadline:
        new_children = {c for c in new_children if _alive(c)}
        if new_children:
            time.sleep(0.01)
    new_sockets = _socket_inodes() - sockets_before
    bound = _bound(new_sockets) if new_sockets else []
    for pid in new_children:  # clean up, then report
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (OSError, ChildProcessError):
            pass
    problems = []
    if new_children:
        problems.append(f"child process(es) {sorted(new_children)} still running")
    if bound:
        problems.append(f"bound socket(s) still open: {', '.join(bound)}")
    if problems:
        pytest.fail(f"{request.node.nodeid} left behind: {'; '.join(problems)}", pytrace=False)



pytest_plugins = ["pytester"]  # tests/test_leak_guard.py runs the guard on tests that leak
