"""`teleop bench loop`: cyclictest's histogram is read bin for bin, the figures reported are those of the two
runs, and a missing cyclictest is a clear message with the command that installs it. Timings are not asserted
(a benchmark, on a shared machine)."""

import json
import shutil

import numpy as np
import pytest

from teleop.rt import cli, cyclictest
from teleop.rt.cyclictest import CyclictestError, parse_histogram


def cyclictest_histogram(samples_us, max_us):
    """The text cyclictest writes with --histogram=max_us --histfile for one thread."""
    samples_us = np.asarray(samples_us)
    inside = samples_us[samples_us < max_us]
    lines = [f"{b:06d} {int(np.sum(inside == b)):06d}" for b in range(max_us)]
    lines += ["# Histogram", f"# Total: {inside.size:09d}", f"# Min Latencies: {samples_us.min():05d}",
              f"# Avg Latencies: {int(samples_us.mean()):05d}", f"# Max Latencies: {samples_us.max():05d}",
              f"# Histogram Overflows: {int(np.sum(samples_us >= max_us)):05d}",
              "# Histogram Overflow at cycle number:", "# Thread 0:", ""]
    return "\n".join(lines)


def test_cyclictests_histogram_gives_the_percentiles_of_its_samples():
    rng = np.random.default_rng(3)
    samples = np.concatenate([rng.integers(20, 120, 9990), [400, 950, 5000] * 3 + [7000]])
    h = parse_histogram(cyclictest_histogram(samples, 1000), 1000)
    assert h.count == samples.size and h.overflows == 4 and h.max_ns == 7_000_000
    for q in (50, 99, 99.9):
        assert h.percentile_us(q) == np.percentile(samples, q, method="inverted_cdf")


@pytest.mark.parametrize("text, message", [
    ("000001 000002 000003\n# Total: 5\n# Max Latencies: 1\n", "expected 'BIN COUNT' of one thread"),
    ("000001 000002\n# Max Latencies: 1\n", "no '# Total'"),
    ("000001 000002\n# Total: 3\n# Max Latencies: 1\n", "histogram bins sum to 2, '# Total' says 3"),
])
def test_a_histogram_that_does_not_add_up_is_refused(text, message):
    with pytest.raises(CyclictestError, match=message):
        parse_histogram(text, 10)


needs_cyclictest = pytest.mark.skipif(cyclictest.find() is None, reason=cyclictest.INSTALL_HINT)


@needs_cyclictest
def test_bench_loop_reports_both_runs_and_their_ratio(capsys):
    assert cli.main(["bench", "loop", "--seconds", "0.3", "--rounds", "2", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["cycles"] == 300 and r["rounds"] == 2 and r["cyclictest_error"] is None
    for side in ("ours", "cyclictest"):
        assert 0 <= r[f"{side}_p50_us"] <= r[f"{side}_p99_us"] <= r[f"{side}_p99_9_us"] <= r[f"{side}_max_us"]
    assert r["ratio_p99"] == pytest.approx(r["ours_p99_us"] / max(r["cyclictest_p99_us"], 1), abs=1e-3)
    assert abs(r["drift_cycles"]) < 1  # absolute deadlines: the loop keeps to the wall clock
    assert r["within_budget"] == (r["ratio_p99"] <= 1.5)


def test_a_missing_cyclictest_says_how_to_install_it(capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))  # nothing on it
    assert cli.main(["bench", "loop", "--seconds", "0.1", "--json"]) == 1
    r = json.loads(capsys.readouterr().out)
    assert "apt-get install rt-tests" in r["cyclictest_error"] and r["ratio_p99"] is None
    assert r["ours_p50_us"] >= 0 and r["within_budget"] is False
    assert cli.main(["bench", "loop", "--seconds", "0.1"]) == 1
    assert "cyclictest is missing: install it with `apt-get install rt-tests`" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--seconds", "0"], "--seconds = 0: allowed 0.1 to 3600"),
    (["--priority", "100"], "--priority = 100: allowed 1 to 99"),
    (["--rounds", "0"], "--rounds = 0: allowed 1 to 100"),
    (["--spin-us", "x"], "--spin-us = 'x': expected a number, allowed 1 to 1000"),
    (["--wait", "busy"], "invalid choice: 'busy'"),
])
def test_bench_loop_refuses_bad_options_naming_them(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "loop", *args])
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_a_cpu_this_process_may_not_use_is_a_usage_error(capsys):
    assert cli.main(["bench", "loop", "--cpu", "4095", "--seconds", "0.1"]) == 2
    assert "--cpu = 4095: allowed one of the CPUs this process may use" in capsys.readouterr().err


def test_require_rt_without_the_privilege_is_a_usage_error_naming_what_is_missing(tmp_path):
    """A real process with RLIMIT_RTPRIO 0 and, as root, no capabilities: `--require-rt` exits 2 with the cause."""
    import os
    import resource
    import subprocess
    import sys

    def limits():
        resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))

    cmd = [sys.executable, "-m", "teleop.rt.cli", "bench", "loop", "--seconds", "0.1", "--require-rt"]
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root and setpriv (util-linux) is missing: cannot drop the privileges")
        cmd = ["setpriv", "--bounding-set=-all", "--inh-caps=-all", *cmd]
    out = subprocess.run(cmd, preexec_fn=limits, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "teleop bench: error: SCHED_FIFO priority 80 not applied" in out.stderr and "LimitRTPRIO=80" in out.stderr
