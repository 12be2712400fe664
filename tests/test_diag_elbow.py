"""`teleop diag elbow` as a process: it listens where the hardware file says and reports the operator's psi from
a simulated tracker sending over loopback UDP, counting a bad datagram; without a tracker table it exits 2."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from teleop.controllers.swivel import swivel_angle
from teleop.sim_hw.elbow_tracker_sim import ElbowTrackerSim
from teleop.sim_hw.operator_arm import ArmGeometry, OperatorArm

ROOT = Path(__file__).resolve().parents[1]
HW = ROOT / "config" / "hardware"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tracker_file(tmp_path: Path) -> Path:
    text = (HW / "master_io_board.toml").read_text().replace(
        'robot_config = "../master.toml"', f'robot_config = "{(ROOT / "config" / "master.toml").resolve()}"')
    path = tmp_path / "master_elbow.toml"
    path.write_text(text + '\n[hardware.elbow_tracker]\ntracker_host = "127.0.0.1"\nlocal_port = 47210\n')
    return path


def _diag(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "teleop.rt.cli", "diag", "elbow", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, **kw)


def test_diag_elbow_reports_the_operators_psi_from_udp_datagrams(tmp_path):
    port = _free_port()
    proc = _diag("--config", str(_tracker_file(tmp_path)), "--port", str(port), "--samples", "1500", "--json")
    wrist = (0.35, 0.0, 0.0)
    arm = OperatorArm(ArmGeometry(p_shoulder_m=(0.0, -0.25, 0.35)), ((0.0, 0.6),))
    sim = ElbowTrackerSim(arm, rate_hz=250.0, noise_m=0.0)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.bind(("127.0.0.1", 0))
            tx.sendto(b"not a sample", ("127.0.0.1", port))
            deadline = time.monotonic() + 60.0
            k = 0
            while proc.poll() is None and time.monotonic() < deadline:
                data = sim.sample(k * 4_000_000, wrist)
                tx.sendto(data, ("127.0.0.1", port))
                if k % 50 == 0:  # the listener may start after the first datagrams: repeat the bad one
                    tx.sendto(b"not a sample", ("127.0.0.1", port))
                k += 1
                time.sleep(0.004)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    r = json.loads(out)
    s, e, w = arm.points(0.0, wrist)
    assert r["ok"] and r["samples"] > 0 and r["fresh"] and not r["held"]
    assert r["psi_sent_deg"] == pytest.approx(math.degrees(swivel_angle(s, e, w, (0, 0, 1))), abs=1e-3)
    assert r["counters"]["dropped_truncated"] >= 1 and r["cycles"] == 1500


def test_diag_elbow_without_a_tracker_table_is_a_config_error():
    proc = _diag("--config", str(HW / "master_io_board.toml"), "--samples", "10")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "no [hardware.elbow_tracker] table" in err


def test_diag_elbow_without_a_sample_exits_1(tmp_path):
    proc = _diag("--config", str(_tracker_file(tmp_path)), "--port", str(_free_port()), "--samples", "50", "--json")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and json.loads(out)["samples"] == 0
