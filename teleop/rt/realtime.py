"""Real-time set-up of a process: SCHED_FIFO priority, locked memory, CPU affinity (DESIGN.md section 10).

Each step is optional and reported; a missing privilege is a warning in the returned report (or an error when
required), never a crash.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import dataclass, field

from teleop.errors import TeleopError

MCL_CURRENT, MCL_FUTURE = 1, 2


class RealtimeSetupError(TeleopError):
    """A required real-time setting could not be applied (no privilege, no such CPU)."""


@dataclass
class RealtimeReport:
    fifo_priority: int | None = None  # the SCHED_FIFO priority in force, or None
    memory_locked: bool = False
    cpus: tuple[int, ...] = ()
    cpus_before: tuple[int, ...] = ()  # the affinity before, for restore_normal_scheduling
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"fifo_priority": self.fifo_priority, "memory_locked": self.memory_locked,
                "cpus": list(self.cpus), "warnings": list(self.warnings)}


def apply_realtime(priority: int | None = 80, lock_memory: bool = True, cpus: tuple[int, ...] | None = None,
                   require: bool = False) -> RealtimeReport:
    """Apply what is asked; with `require`, any failure raises RealtimeSetupError instead of warning."""
    report = RealtimeReport(cpus_before=tuple(sorted(os.sched_getaffinity(0))))

    def fail(message: str) -> None:
        if require:
            raise RealtimeSetupError(message)
        report.warnings.append(message)

    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
        except (OSError, ValueError) as exc:
            fail(f"CPU affinity {list(cpus)} not applied: {exc}")
    report.cpus = tuple(sorted(os.sched_getaffinity(0)))
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            report.fifo_priority = priority
        except (OSError, PermissionError) as exc:
            fail(f"SCHED_FIFO priority {priority} not applied ({exc}); needs root or LimitRTPRIO")
    if lock_memory:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            report.memory_locked = True
        else:
            fail(f"mlockall failed ({os.strerror(ctypes.get_errno())}); needs root or LimitMEMLOCK=infinity")
    return report


def restore_normal_scheduling(report: RealtimeReport | None = None) -> None:
    """Back to SCHED_OTHER and, given apply_realtime's report, to the CPUs the process had before (for a
    benchmark that must not hog or pin the process after it has finished)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass
    if report is not None and report.cpus_before:
        try:
            os.sched_setaffinity(0, set(report.cpus_before))
        except OSError:
            pass
    if report is not None and report.memory_locked:
        ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True).munlockall()
