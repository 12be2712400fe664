"""`teleop bench canbus`: one JSON object with the figures, and clear refusals (exit 2) of what cannot run."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

TELEOP = [sys.executable, "-m", "teleop.rt.cli"]


def _run(*args, tmp_path):
    env = {**os.environ, "TELEOP_CAN_IPC_DIR": str(tmp_path)}
    return subprocess.run([*TELEOP, "bench", "canbus", *args], capture_output=True, text=True, timeout=120, env=env)


def test_json_is_one_object_with_the_figures(tmp_path):
    r = _run("--buses", "1", "--cycles", "100", "--json", tmp_path=tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert {"interface", "buses", "round_trip_us_p50", "round_trip_us_p99", "read_write_us_p50", "read_write_us_p99",
            "answers_late", "send_us", "recv_us", "send_raw_us", "recv_raw_us"} <= out.keys()
    assert out["frames_per_cycle"] == 17 and out["read_write_us_p50"] > 0


def test_the_transport_mode_times_read_and_write(tmp_path):
    r = _run("--transport", "slave", "--cycles", "100", "--json", tmp_path=tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["side"] == "slave" and out["read_us_p50"] > 0 and out["write_us_p50"] > 0


@pytest.mark.parametrize("args,words", [(("--interface", "nope"), "--interface = 'nope'"),
                                        (("--interface", "virtual"), "does not reach another process"),
                                        (("--cycles", "5"), "--cycles = 5: allowed >= 100"),
                                        (("--buses", "9"), "--buses")])
def test_what_cannot_run_is_refused_naming_the_option(tmp_path, args, words):
    r = _run(*args, tmp_path=tmp_path)
    assert r.returncode == 2 and words in r.stderr and r.stdout == ""
