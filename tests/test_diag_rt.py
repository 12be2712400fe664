"""`teleop diag rt`: the grading of wake lateness against the 1 ms budget, the system checks on crafted kernel
and CPU facts, the privileges tried and undone, and one short real run."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from teleop.rt.cli import main
from teleop.rt.loop_test import (
    CYCLE_P99_BUDGET_NS,
    FAIL,
    OK,
    WARN_P99_NS,
    WARNING,
    grade_lateness,
    run_loop,
    worst,
)
from teleop.rt.rt_preflight import (
    check_fair_server,
    check_governor,
    check_isolation,
    check_kernel,
    check_memlock,
    check_sched_fifo,
    parse_cpu_list,
)

PERIOD_NS = 1_000_000
SLACK_NS = PERIOD_NS - CYCLE_P99_BUDGET_NS
US = 1000


def _samples(typical_us: float, n: int = 10_000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (rng.exponential(typical_us, n) * US).astype(np.int64)


def test_a_quiet_loop_is_ok():
    g = grade_lateness(_samples(10), PERIOD_NS)
    assert g.grade == OK and g.overruns == 0 and g.reasons == [] and g.lateness_us_p99 < 100


def test_a_p99_above_the_warning_bound_is_a_warning():
    g = grade_lateness(_samples(40), PERIOD_NS)  # exponential: p99 = 4.6 x mean = 184 us
    assert g.grade == WARNING and WARN_P99_NS / US < g.lateness_us_p99 < SLACK_NS / US
    assert "little margin" in g.reasons[0]


def test_one_wake_beyond_the_slack_is_a_warning_naming_it():
    lateness = _samples(10)
    lateness[1234] = SLACK_NS + 50 * US
    g = grade_lateness(lateness, PERIOD_NS)
    assert g.grade == WARNING and g.beyond_slack == 1 and g.overruns == 0
    assert g.lateness_us_max == (SLACK_NS + 50 * US) / US


def test_a_wake_exactly_at_the_slack_still_fits_the_budget():
    lateness = _samples(10)
    lateness[0] = SLACK_NS
    assert grade_lateness(lateness, PERIOD_NS).grade == OK


@pytest.mark.parametrize("overrun_fraction, grade", [(0.0005, WARNING), (0.002, FAIL)])
def test_overruns_above_a_tenth_of_a_percent_fail(overrun_fraction, grade):
    lateness = _samples(10)
    k = int(overrun_fraction * len(lateness))
    lateness[:k] = PERIOD_NS + 5 * US
    g = grade_lateness(lateness, PERIOD_NS, missed_cycles=k)
    assert g.grade == grade and g.overruns == k and g.missed_cycles == k


def test_a_p99_beyond_the_slack_fails():
    lateness = _samples(10)
    lateness[: len(lateness) // 50] = SLACK_NS + 100 * US  # 2 % of the wakes too late for the cycle's work
    g = grade_lateness(lateness, PERIOD_NS)
    assert g.grade == FAIL and "1 %" in g.reasons[0]


def test_more_lateness_never_gives_a_better_grade():
    rng = np.random.default_rng(4)
    rank = {OK: 0, WARNING: 1, FAIL: 2}
    for trial in range(200):
        base = _samples(rng.uniform(1, 150), n=2000, seed=trial)
        worse = base + (rng.random(2000) < rng.uniform(0, 0.05)) * rng.integers(0, 2 * PERIOD_NS, 2000)
        assert rank[grade_lateness(worse, PERIOD_NS).grade] >= rank[grade_lateness(base, PERIOD_NS).grade]


def test_bad_samples_are_refused():
    with pytest.raises(ValueError, match="non-empty"):
        grade_lateness(np.zeros(0), PERIOD_NS)
    with pytest.raises(ValueError, match="period_ns"):
        grade_lateness(np.zeros(10), CYCLE_P99_BUDGET_NS)


def test_worst_of_grades():
    assert worst([OK, WARNING, OK]) == WARNING and worst([WARNING, FAIL]) == FAIL and worst([]) == OK


# ---- the system checks on crafted facts -------------------------------------------------------------------


def _tree(root, files: dict[str, str]):
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text + "\n")
    return root


@pytest.mark.parametrize("version, files, grade, says", [
    ("#1 SMP PREEMPT_RT Fri", {}, OK, "PREEMPT_RT kernel"),
    ("#1 SMP PREEMPT_DYNAMIC", {"sys/kernel/realtime": "1"}, OK, "PREEMPT_RT kernel"),
    ("#1 SMP PREEMPT_DYNAMIC", {}, WARNING, "preempt=full"),
    ("#1 SMP", {"sys/kernel/realtime": "0"}, WARNING, "linux-image-rt-amd64"),
])
def test_kernel_check(tmp_path, version, files, grade, says):
    c = check_kernel(_tree(tmp_path, files), uname_version=version)
    assert c.grade == grade and says in c.message


def test_a_cpu_off_the_performance_governor_is_named(tmp_path):
    root = _tree(tmp_path, {"sys/devices/system/cpu/cpu0/cpufreq/scaling_governor": "performance",
                            "sys/devices/system/cpu/cpu1/cpufreq/scaling_governor": "powersave"})
    c = check_governor(root)
    assert c.grade == WARNING and "cpu1: powersave" in c.message and "cpu0" not in c.message
    assert "cpupower frequency-set -g performance" in c.message
    (root / "sys/devices/system/cpu/cpu1/cpufreq/scaling_governor").write_text("performance\n")
    assert check_governor(root).grade == OK
    assert check_governor(tmp_path / "no_cpufreq").grade == OK


def test_isolated_cpus_from_sysfs_and_the_command_line(tmp_path):
    root = _tree(tmp_path, {"sys/devices/system/cpu/isolated": "2-3",
                            "proc/cmdline": "quiet isolcpus=managed_irq,domain,2-3 nohz_full=2-3 rcu_nocbs=2-3"})
    c = check_isolation(root)
    assert c.grade == OK and c.value["isolated"] == [2, 3] and c.value["nohz_full"] == "2-3"
    bare = _tree(tmp_path / "bare", {"sys/devices/system/cpu/isolated": "", "proc/cmdline": "quiet"})
    c = check_isolation(bare)
    assert c.grade == WARNING and "isolcpus=" in c.message and "CPUAffinity=" in c.message


def test_the_fair_class_server_is_judged_by_its_runtime_per_cpu_or_else_by_the_kernel_release(tmp_path):
    server = "sys/kernel/debug/sched/fair_server"
    on = _tree(tmp_path / "on", {f"{server}/cpu0/runtime": "50000000", f"{server}/cpu1/runtime": "0"})
    c = check_fair_server(on, release="6.18.44")
    assert c.grade == WARNING and c.value == {"cpu0": 50_000_000, "cpu1": 0}
    assert "cpu0 (50 ms per period)" in c.message and "runtime" in c.message and "CPUAffinity=" in c.message
    off = _tree(tmp_path / "off", {f"{server}/cpu0/runtime": "0", f"{server}/cpu1/runtime": "0"})
    assert check_fair_server(off, release="6.18.44").grade == OK
    unreadable = _tree(tmp_path / "none", {"proc/cmdline": "quiet"})
    c = check_fair_server(unreadable, release="6.12.0-rt5")
    assert c.grade == WARNING and "on by default" in c.message
    for old in ("6.11.9", "5.10.0-28-rt-amd64", "4.19.0"):
        assert check_fair_server(unreadable, release=old).grade == OK, old


@pytest.mark.parametrize("text, cpus", [("", ()), (None, ()), ("3", (3,)), ("1,3-5", (1, 3, 4, 5)),
                                        ("managed_irq,domain,2-3", (2, 3))])
def test_parse_cpu_list(text, cpus):
    assert parse_cpu_list(text) == cpus


def test_privileges_are_tried_then_undone():
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    c = check_sched_fifo(80)
    try:  # the check's verdict is what the kernel says when asked the same
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(80))
        permitted = True
        os.sched_setscheduler(0, policy, param)
    except PermissionError:
        permitted = False
    assert (c.grade == OK) == permitted
    if not permitted:
        assert "LimitRTPRIO=80" in c.message
    assert os.sched_getscheduler(0) == policy and os.sched_getparam(0) == param
    m = check_memlock()
    locked_kb = [line for line in open("/proc/self/status") if line.startswith("VmLck")][0].split()[1]
    assert int(locked_kb) == 0 and (m.grade == OK or "LimitMEMLOCK=infinity" in m.message)


# ---- the loop itself ----------------------------------------------------------------------------------------


def test_the_loop_never_wakes_before_a_deadline_and_keeps_the_schedule():
    n = 200
    result = run_loop(PERIOD_NS, n)
    assert len(result.lateness_ns) == n and result.lateness_ns.min() >= 0
    # absolute deadlines: the run lasts n periods (plus the missed ones and the last wake's lateness), no drift
    assert result.elapsed_ns >= (n + result.missed_cycles) * PERIOD_NS


def test_bad_options_are_usage_errors(capsys):
    for argv, says in ((["--seconds", "0"], "--seconds = 0"), (["--seconds", "abc"], "--seconds = 'abc'"),
                       (["--priority", "100"], "--priority = '100'")):
        with pytest.raises(SystemExit) as exc:
            main(["diag", "rt", *argv])
        assert exc.value.code == 2 and says in capsys.readouterr().err
    assert main(["diag", "rt", "--cpu", "4096", "--seconds", "0.1"]) == 2
    assert "--cpu = 4096" in capsys.readouterr().err


def test_a_one_second_run_reports_every_check_and_exits_by_its_grade():
    done = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "diag", "rt", "--seconds", "1", "--json"],
                          capture_output=True, text=True, timeout=60)
    r = json.loads(done.stdout)
    assert done.returncode == (1 if r["grade"] == FAIL else 0)
    assert [c["name"] for c in r["checks"]] == ["kernel", "sched_fifo", "memlock", "cpu_governor", "isolated_cpus",
                                                "rt_throttling", "fair_server", "loop"]
    assert r["grade"] == worst(c["grade"] for c in r["checks"])
    assert r["loop"]["cycles"] == 1000 and 0 <= r["loop"]["lateness_us_p50"] <= r["loop"]["lateness_us_p99"] \
        <= r["loop"]["lateness_us_max"]
    assert len(r["next_steps"]) == sum(c["grade"] != OK for c in r["checks"])
    assert r["loop"]["elapsed_s"] >= 1.0


def test_the_in_process_run_puts_scheduling_and_affinity_back():
    from teleop.rt.rt_diag import diagnose

    affinity, policy = os.sched_getaffinity(0), os.sched_getscheduler(0)
    r = diagnose(0.1)
    assert r["loop"]["cycles"] == 100
    assert os.sched_getaffinity(0) == affinity and os.sched_getscheduler(0) == policy


def test_help_has_an_example_and_diag_lists_its_commands():
    from teleop.rt.commands.diag import DIAG_COMMANDS

    out = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "diag", "rt", "--help"], capture_output=True,
                         text=True, timeout=60, check=True).stdout
    assert "example:" in out and "default: 10)" in " ".join(out.split())
    listed = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "diag", "--help"], capture_output=True,
                            text=True, timeout=60, check=True).stdout
    assert all(name in listed for name in DIAG_COMMANDS)


# ---- cyclictest alongside ---------------------------------------------------------------------------------

_HISTOGRAM = "# /dev/cpu_dma_latency set to 0us\n" + "".join(
    f"{us:06d} {count:06d}\n" for us, count in [(0, 0), (1, 0), (10, 0)]) + "".join(
    f"{us:06d} {count:06d}\n" for us, count in zip(range(11, 20), [100, 300, 100, 200, 200, 80, 10, 5, 4])) + \
    "# Total: 000000999\n# Min Latencies: 00011\n# Avg Latencies: 00013\n# Max Latencies: 00019\n" \
    "# Histogram Overflows: 00001\n"


def test_cyclictest_histogram_percentiles():
    from teleop.rt.cyclictest import parse_histogram

    # "# Total" counts the binned samples, not the overflow (as cyclictest writes it); cumulative counts 100, 400, 500 (p50 at 13 us), 700, 900, 980, 990 (p99 at 17 us), 995, 999
    hist = parse_histogram(_HISTOGRAM, 20000)
    assert (hist.count, hist.percentile_us(50), hist.percentile_us(99), hist.max_ns, hist.overflows) == \
        (1000, 13, 17, 19000, 1)


def test_a_p99_in_the_overflow_is_bounded_by_the_max():
    from teleop.rt.cyclictest import parse_histogram

    text = "000005 000010\n# Total: 000010\n# Max Latencies: 25000\n# Histogram Overflows: 00090\n"
    assert parse_histogram(text, 20000).percentile_us(99) == 25000


def test_cyclictest_output_without_a_histogram_is_an_error():
    from teleop.rt.cyclictest import CyclictestError, parse_histogram

    with pytest.raises(CyclictestError):
        parse_histogram("T: 0 ( 123) P:80 I:1000 C:   1000 Min: 11 Act: 13 Avg: 13 Max: 19\n", 20000)


@pytest.mark.parametrize("loop_p99_us, machine_p99_us, grade", [(60, 50, OK), (150, 50, WARNING), (20, 5, OK),
                                                                 (150, 120, OK)])
def test_the_loop_is_compared_with_cyclictest_by_p99_ratio(loop_p99_us, machine_p99_us, grade):
    from teleop.rt.rt_diag import compare_cyclictest

    c = compare_cyclictest(loop_p99_us, {"p99_us": machine_p99_us, "max_us": 300, "cycles": 1000})
    assert c["grade"] == grade and c["value"]["p99_ratio"] == pytest.approx(loop_p99_us / machine_p99_us, abs=1e-3)


def test_cyclictest_asked_for_but_not_installed_is_a_usage_error(monkeypatch, capsys):
    import teleop.rt.cyclictest

    monkeypatch.setattr(teleop.rt.cyclictest.shutil, "which", lambda name: None)
    assert main(["diag", "rt", "--seconds", "0.1", "--cyclictest"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "install rt-tests" in err


def test_a_run_with_cyclictest_reports_both_on_the_same_cpu_and_priority():
    import shutil

    if shutil.which("cyclictest") is None:  # .ci/run installs rt-tests; a developer machine may lack it
        pytest.skip("cyclictest (rt-tests) not installed")
    done = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "diag", "rt", "--seconds", "0.5", "--cyclictest",
                           "--cpu", "0", "--priority", "70", "--json"], capture_output=True, text=True, timeout=90)
    if check_sched_fifo(70).grade != OK:  # cyclictest itself needs the privilege: refused, said why
        assert done.returncode == 2 and "privileges" in done.stderr
        return
    r = json.loads(done.stdout)
    (c,) = [c for c in r["checks"] if c["name"] == "cyclictest"]
    assert " -p 70 " in c["value"]["command"] and " -a 0 " in c["value"]["command"] and c["value"]["cycles"] == 500
    assert c["value"]["p50_us"] <= c["value"]["p99_us"] <= c["value"]["max_us"]
    assert r["loop"]["scheduling"]["cpus"] == [0] and r["loop"]["scheduling"]["fifo_priority"] == 70
