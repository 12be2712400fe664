"""The load of a one-machine run (teleop.rt.cpu_load): each CPU's busy share from /proc/stat, each process's from
/proc/PID/stat, the kernel's real-time budget, and the warning for a CPU that ran out of it."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from teleop.rt.cpu_load import (CpuLoad, cpu_text, cpu_ticks, rt_budget_us, saturation_warnings)

# user nice system idle iowait irq softirq steal guest guest_nice
STAT_HEAD = "cpu  100 0 50 800 50 0 0 0 0 0\n"


def _machine(root: Path, cpus: dict[int, tuple[int, ...]], runtime_us: str = "950000",
             period_us: str = "1000000") -> None:
    (root / "proc/sys/kernel").mkdir(parents=True, exist_ok=True)
    (root / "proc/stat").write_text(STAT_HEAD + "".join(
        f"cpu{n} {' '.join(map(str, ticks))} 0 0\n" for n, ticks in cpus.items()) + "intr 1 2 3\nctxt 99\n")
    (root / "proc/sys/kernel/sched_rt_runtime_us").write_text(runtime_us + "\n")
    (root / "proc/sys/kernel/sched_rt_period_us").write_text(period_us + "\n")


def test_busy_ticks_leave_out_idle_and_iowait_and_count_steal(tmp_path):
    _machine(tmp_path, {0: (10, 1, 5, 70, 4, 2, 3, 5), 1: (0, 0, 0, 100, 0, 0, 0, 0)})
    assert cpu_ticks(tmp_path) == {0: (26, 100), 1: (0, 100)}  # the "cpu" total line is not a CPU
    (tmp_path / "proc/stat").write_text("cpu0 1 2 3\n\ncpu1 0 0 0 10 0 0 0 0\n")  # a short line, an empty one
    assert cpu_ticks(tmp_path) == {1: (0, 10)}
    assert cpu_ticks(tmp_path / "nowhere") == {}


@pytest.mark.parametrize("runtime, period, expected", [("950000", "1000000", (950000, 1000000)),
                                                      ("-1", "1000000", None),  # throttling off
                                                      ("2000000", "1000000", (1000000, 1000000)),
                                                      ("x", "1000000", None), ("950000", "0", None)])
def test_the_real_time_budget_is_read_from_the_kernel_settings(tmp_path, runtime, period, expected):
    _machine(tmp_path, {0: (0,) * 8}, runtime, period)
    assert rt_budget_us(tmp_path) == expected
    assert rt_budget_us(tmp_path / "nowhere") is None


def _child(code: str, cpu: int) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", code])
    os.sched_setaffinity(proc.pid, {cpu})
    return proc


BUSY = "import time\nend = time.monotonic() + 20\nwhile time.monotonic() < end: pass\n"
# a parent that forks a busy child running its own command line: a node and its recorder
FORKS_A_BUSY_CHILD = ("import os, time\nif os.fork() == 0:\n    end = time.monotonic() + 20\n"
                      "    while time.monotonic() < end: pass\n    os._exit(0)\ntime.sleep(20)\n")


def test_real_processes_get_their_share_of_the_time_between_the_samples(tmp_path):
    cpu = sorted(os.sched_getaffinity(0))[-1]
    _machine(tmp_path, {cpu: (0, 0, 0, 1000, 0, 0, 0, 0)})
    procs = {"busy": _child(BUSY, cpu), "idle": _child("import time; time.sleep(20)", cpu),
             "node": _child(FORKS_A_BUSY_CHILD, cpu)}
    try:
        time.sleep(0.5)  # the interpreters started, the fork done
        load = CpuLoad(root=tmp_path)
        assert load.summary() is None  # no sample yet
        load.start({name: p.pid for name, p in procs.items()}, nodes=("node", "absent"))
        assert set(load.pids) == {"busy", "idle", "node", "node recorder"}
        time.sleep(1.5)
        _machine(tmp_path, {cpu: (100, 0, 100, 1800, 0, 0, 0, 0)})  # the machine's counters moved on
        load.stop()
        s = load.summary()
    finally:
        for p in procs.values():
            p.kill()
            p.wait()
    assert s["span_s"] >= 1.5
    shares = {name: p["cpu_percent"] for name, p in s["processes"].items()}
    # two busy processes share one CPU (with whatever else the machine runs there): each far above the sleeper
    # and the sleeping parent, together at most the CPU (its 100 Hz ticks allow a point or two)
    assert min(shares["busy"], shares["node recorder"]) > max(5.0, 5 * max(shares["idle"], shares["node"])), shares
    assert shares["busy"] + shares["node recorder"] <= 103.0, shares
    assert all(p["cpus"] == [cpu] and p["realtime"] is False for p in s["processes"].values())
    c = s["cpus"][str(cpu)]
    assert c["busy_percent"] == 20.0 and sorted(c["processes"]) == ["busy", "idle", "node", "node recorder"]
    assert c["realtime_percent"] == 0.0 and s["saturated"] == []  # busy, but nothing of the run is real-time


class _FakeProcesses:
    """CPU seconds, affinity and policy of made-up processes, for CpuLoad's arithmetic."""

    def __init__(self, monkeypatch, table: dict[int, tuple[list[int], bool]]):
        import teleop.rt.cpu_load as cpu_load

        self.used = {pid: 0.0 for pid in table}
        monkeypatch.setattr(cpu_load, "cpu_s", lambda pid: self.used.get(pid))
        monkeypatch.setattr(cpu_load, "cpus_of", lambda pid: table[pid][0])
        monkeypatch.setattr(cpu_load, "_realtime", lambda pid: table[pid][1])
        monkeypatch.setattr(cpu_load, "forked_children", lambda pid: [])


def _run(tmp_path, monkeypatch, shares: dict[str, float], span_s: float = 2.0):
    """A CpuLoad over made-up processes on CPU 0 (the first three real-time, the last on every CPU): each used
    shares[name] % of span_s; CPU 0 busy 99 % meanwhile."""
    names = list(shares)
    table = {100 + i: ([0] if i < len(names) - 1 else [0, 1], i < 3) for i in range(len(names))}
    fake = _FakeProcesses(monkeypatch, table)
    _machine(tmp_path, {0: (0, 0, 0, 1000, 0, 0, 0, 0), 1: (0, 0, 0, 1000, 0, 0, 0, 0)})
    load = CpuLoad(root=tmp_path)
    load.start({n: 100 + i for i, n in enumerate(names)})
    for i, n in enumerate(names):
        fake.used[100 + i] = shares[n] / 100.0 * span_s
    _machine(tmp_path, {0: (990, 0, 0, 1010, 0, 0, 0, 0), 1: (100, 0, 0, 1900, 0, 0, 0, 0)})
    load._t1 = load._t0 + span_s  # noqa: SLF001 - the span the shares were made for
    load._proc1 = load._sample_processes()  # noqa: SLF001
    load._cpu1 = cpu_ticks(tmp_path)  # noqa: SLF001
    return load.summary()


def test_a_cpu_is_saturated_when_the_runs_real_time_processes_on_it_use_the_real_time_share(tmp_path, monkeypatch):
    s = _run(tmp_path, monkeypatch, {"master": 50.0, "sim-hw master": 40.0, "master recorder": 5.0, "demo": 3.0})
    c = s["cpus"]["0"]
    assert c["realtime_percent"] == 95.0 and c["busy_percent"] == 99.0
    assert sorted(c["processes"]) == ["master", "master recorder", "sim-hw master"]  # "demo" is on every CPU
    assert "1" not in s["cpus"]  # no process of the run is pinned there
    assert s["saturated"] == ["0"]  # 95 >= 95 - 2


def test_a_cpu_busy_with_other_work_is_not_saturated_by_the_run(tmp_path, monkeypatch):
    s = _run(tmp_path, monkeypatch, {"slave": 25.0, "sim-hw slave": 15.0, "slave recorder": 2.0, "demo": 1.0})
    assert s["cpus"]["0"]["busy_percent"] == 99.0 and s["cpus"]["0"]["realtime_percent"] == 42.0
    assert s["saturated"] == []


def test_samples_too_close_together_give_no_figures(tmp_path, monkeypatch):
    assert _run(tmp_path, monkeypatch, {"a": 90.0, "b": 9.0, "c": 1.0, "d": 0.0}, span_s=0.2) is None


def _summary(realtime: float, share: float | None = 95.0) -> dict:
    return {"span_s": 10.0, "realtime_share_percent": share,
            "saturated": ["0"] if realtime >= (share or 100) - 2 else [],
            "processes": {"master": {"cpu_percent": 50.4, "cpus": [0], "realtime": True},
                          "sim-hw master": {"cpu_percent": 42.0, "cpus": [0], "realtime": True},
                          "master recorder": {"cpu_percent": 3.1, "cpus": [0], "realtime": True},
                          "demo": {"cpu_percent": 1.0, "cpus": [0, 1], "realtime": False}},
            "cpus": {"0": {"busy_percent": 97.2, "realtime_percent": realtime,
                           "processes": ["sim-hw master", "master", "master recorder"]}}}


def test_a_saturated_cpu_is_named_with_its_processes_the_kernel_budget_and_the_lateness(tmp_path):
    _machine(tmp_path, {0: (0,) * 8})
    loop = {"master": {"lateness_max_us": 49812.0}, "slave": {"lateness_max_us": 900.0}}
    [line] = saturation_warnings(_summary(95.5), loop, root=tmp_path)
    assert line.startswith("the run's real-time processes on CPU 0 used 96 % of it (master 50 %, sim-hw master 42 %, "
                           "master recorder 3 %; busy 97 % in all)"), line
    assert "sched_rt_runtime_us 950000 of sched_rt_period_us 1000000" in line
    assert "stopped them 50 ms of every 1000 ms" in line
    assert "the master node's longest lateness 49.8 ms" in line and "slave" not in line  # not on CPU 0
    assert "too slow" in line
    assert saturation_warnings(_summary(60.0), loop, root=tmp_path) == []
    assert saturation_warnings(None, loop) == []


def test_without_real_time_throttling_a_cpu_saturates_at_its_whole_time(tmp_path):
    _machine(tmp_path, {0: (0,) * 8}, runtime_us="-1")
    [line] = saturation_warnings(_summary(99.0, share=None), {}, root=tmp_path)
    assert "real-time throttling off" in line and "sched_rt_runtime_us" not in line


def test_the_text_gives_each_cpu_then_the_processes_free_to_run_anywhere():
    text = cpu_text(_summary(95.5))
    assert text == ("  cpu over 10.0 s: CPU 0 busy 97 %, the run's real-time 96 % (master 50 %, sim-hw master 42 %, "
                    "master recorder 3 %); "
                    "on any CPU: demo 1 %; saturated: CPU 0")
