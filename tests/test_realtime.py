"""Real-time set-up: applied where permitted, reported, and undone by restore_normal_scheduling."""

import os

from teleop.rt.realtime import apply_realtime, restore_normal_scheduling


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
