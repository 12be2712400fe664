"""`teleop bench soak`: the real-time demo for M minutes with each node's RSS sampled; the keys the issue names, and
the exit code of a soak that Ctrl-C ended early."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from argparse import Namespace

import pytest

from teleop.rt import bench_soak
from tests.hil_rigs import ROOT


@pytest.mark.slow
def test_a_short_soak_reports_each_nodes_rss_the_overruns_and_records_equal_to_cycles(tmp_path):
    done = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "bench", "soak", "--minutes", "0.15", "--out",
                           str(tmp_path / "soak"), "--json"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode in (0, 1), done.stderr[-3000:]
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    assert len(lines) == 1  # exactly one JSON object
    result = json.loads(lines[0])
    for side in ("master", "slave"):
        rss = result["rss_mb"][side]
        assert 20 < rss["start"] <= rss["peak"] and 20 < rss["end"] <= rss["peak"] < 1000, rss
    assert isinstance(result["overruns"], int) and result["overruns"] >= 0
    assert result["records"] == result["cycles"] > 5000  # two nodes, 9 s each at least
    assert result["interrupted"] is None
    assert (done.returncode == 1) == bool(result["failures"]), result["failures"]
    assert (tmp_path / "soak" / "logs" / "soak_processes.csv").exists()
    assert all(math.isfinite(v) for v in (result["rss_mb"]["master"]["start"], result["rss_mb"]["slave"]["end"]))


@pytest.mark.parametrize("interrupted, failures, code", [
    ({"signal": "SIGINT", "after_s": 3.0}, [], 130),
    ({"signal": "SIGTERM", "after_s": 3.0}, [], 143),
    ({"signal": "SIGINT", "after_s": 3.0}, ["slave node exited with code 1"], 1),
    (None, [], 0),
])
def test_the_exit_code_says_a_failure_first_then_the_signal_that_ended_the_run(monkeypatch, interrupted, failures,
                                                                                code, capsys):
    def fake_run(minutes, out, progress=None):
        return {"interrupted": interrupted, "failures": failures}

    monkeypatch.setattr(bench_soak, "run", fake_run)
    assert bench_soak.main(Namespace(json=True, minutes=1.0, out=None)) == code
    assert json.loads(capsys.readouterr().out)["interrupted"] == interrupted
