"""Real-time set-up: applied where permitted, reported (one warning line, or an error when required), and undone
by restore_normal_scheduling; the frozen gc never collects in the loop."""

import gc
import json
import os
import resource
import shutil
import subprocess
import sys

import pytest

from teleop.errors import ConfigError
from teleop.rt.clocks import VirtualClock
from teleop.rt.fixed_rate_loop import FixedRateLoop
from teleop.rt.realtime import RealtimeSettings, apply_realtime, restore_normal_scheduling, setup_realtime


def test_affinity_and_scheduler_are_restored():
    before = os.sched_getaffinity(0)
    report = apply_realtime(priority=None, lock_memory=False, cpus=(min(before),))
    assert report.cpus == (min(before),) and os.sched_getaffinity(0) == {min(before)}
    restore_normal_scheduling(report)
    assert os.sched_getaffinity(0) == before
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_a_cpu_that_does_not_exist_is_a_warning_not_a_crash():
    report = apply_realtime(priority=None, lock_memory=False, cpus=(4096,))
    assert any("CPU affinity" in w for w in report.warnings)
    restore_normal_scheduling(report)


# --- settings, the gc, and a process without the privileges -------------------------------------------------



@pytest.mark.parametrize("kwargs, message", [
    ({"fifo_priority": 0}, "fifo_priority = 0: allowed an integer 1 to 99, or none"),
    ({"fifo_priority": 100}, "fifo_priority = 100: allowed an integer 1 to 99, or none"),
    ({"fifo_priority": "80"}, "fifo_priority = '80': allowed an integer 1 to 99"),
    ({"lock_memory": 1}, "lock_memory = 1: allowed true or false"),
    ({"cpus": (1, 1)}, r"cpus = \[1, 1\]: allowed distinct CPU numbers >= 0"),
    ({"cpus": (-1,)}, r"cpus = \[-1\]: allowed distinct CPU numbers >= 0"),
    ({"cpu_dma_latency_us": -1}, "cpu_dma_latency_us = -1: allowed an integer 0 to 1000000, or none"),
])
def test_bad_realtime_settings_are_refused_naming_the_setting(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        RealtimeSettings(**kwargs)


def test_frozen_gc_never_collects_in_the_loop_even_when_the_step_makes_garbage_cycles():
    collections = []

    def on_gc(phase, info):
        if phase == "start":
            collections.append(info["generation"])

    report = setup_realtime(RealtimeSettings(fifo_priority=None, lock_memory=False, freeze_gc=True))
    gc.callbacks.append(on_gc)
    try:
        assert report.gc_frozen and not gc.isenabled() and gc.get_freeze_count() > 0

        def step(deadline_ns, wake_ns):
            a, b = [], []
            a.append(b), b.append(a)  # a reference cycle: only a collection frees it
            clock.advance(100_000)

        clock = VirtualClock()
        FixedRateLoop(step, 1_000_000, clock).run(5000, start_ns=0)  # > the 700 allocations that trigger gen 0
        assert collections == []
    finally:
        gc.callbacks.remove(on_gc)
        restore_normal_scheduling(report)
    assert gc.isenabled() and gc.get_freeze_count() == 0


_PROBE = ("import json; from teleop.rt.realtime import *\n"
          "try:\n"
          "    r = setup_realtime(RealtimeSettings(fifo_priority=70, lock_memory=True, freeze_gc=True, require={req}))\n"
          "    print(json.dumps({{'warning': r.warning_line(), 'report': r.as_dict()}}))\n"
          "except RealtimeSetupError as e:\n"
          "    print(json.dumps({{'error': str(e)}}))\n")


def _unprivileged(require: bool) -> dict:
    """Run the set-up in a real process that has neither the privilege nor the limits: RLIMIT_RTPRIO and
    RLIMIT_MEMLOCK 0 and, as root, no capabilities (setpriv empties the bounding set before exec)."""

    def limits():
        resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
        resource.setrlimit(resource.RLIMIT_MEMLOCK, (0, 0))

    cmd = [sys.executable, "-c", _PROBE.format(req=require)]
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root and setpriv (util-linux) is missing: cannot drop the privileges")
        cmd = ["setpriv", "--bounding-set=-all", "--inh-caps=-all", *cmd]
    out = subprocess.run(cmd, preexec_fn=limits, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_a_missing_privilege_is_one_warning_line_naming_what_to_grant():
    result = _unprivileged(require=False)
    line = result["warning"]
    assert "\n" not in line and line.startswith("real-time set-up incomplete")
    assert "SCHED_FIFO priority 70 not applied" in line and "LimitRTPRIO=70" in line
    assert "mlockall failed" in line and "LimitMEMLOCK=infinity" in line
    report = result["report"]
    assert report["fifo_priority"] is None and report["memory_locked"] is False
    assert report["gc_frozen"] is True  # needs no privilege: applied all the same


def test_a_missing_privilege_is_an_error_when_real_time_is_required():
    result = _unprivileged(require=True)
    assert "SCHED_FIFO priority 70 not applied" in result["error"]


@pytest.mark.skipif(not os.path.exists("/dev/cpu_dma_latency"), reason="no /dev/cpu_dma_latency on this kernel")
def test_the_cpu_dma_latency_request_is_held_while_set_up_and_released_on_restore():
    report = setup_realtime(RealtimeSettings(fifo_priority=None, lock_memory=False, freeze_gc=False,
                                             cpu_dma_latency_us=0))
    try:
        if report.warnings:
            pytest.skip(report.warning_line())
        fd = report.cpu_dma_latency.fd
        assert os.readlink(f"/proc/self/fd/{fd}") == "/dev/cpu_dma_latency"
    finally:
        restore_normal_scheduling(report)
    assert report.cpu_dma_latency is None and not os.path.exists(f"/proc/self/fd/{fd}")


def test_locking_on_fault_keeps_the_resident_set_while_locking_all_of_it():
    """MCL_ONFAULT: the mappings are locked (VmLck) without being read in at once; a later touch stays resident."""
    probe = ("import json, mmap\nfrom teleop.rt.realtime import *\n"
             "rss = lambda k: int(next(l.split()[1] for l in open('/proc/self/status') if l.startswith(k)))\n"
             "big = mmap.mmap(-1, 64 << 20)  # 64 MB mapped, never touched\n"
             "before = rss('VmRSS:')\n"
             "r = setup_realtime(RealtimeSettings(fifo_priority=None, freeze_gc=False, lock_on_fault={onfault}))\n"
             "print(json.dumps([before, rss('VmRSS:'), rss('VmLck:'), r.memory_locked]))\n")
    results = {}
    for onfault in (True, False):
        out = subprocess.run([sys.executable, "-c", probe.format(onfault=onfault)], capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 0, out.stderr
        results[onfault] = json.loads(out.stdout)
    if not (results[True][3] and results[False][3]):
        pytest.skip("mlockall is not permitted here (RLIMIT_MEMLOCK)")
    before, after, locked, _ = results[True]
    assert after - before < 8 << 10 and locked >= 64 << 10  # kB: locked, not read in
    before, after, _, _ = results[False]
    assert after - before >= 64 << 10  # every mapping faulted in by mlockall
