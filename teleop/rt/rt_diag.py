"""`teleop diag rt`: the system checks, then the 1 kHz loop test set up as a node is (SCHED_FIFO, locked memory,
one CPU), graded together. The overall grade is the worst of all; `next_steps` are the messages of every check
that is not ok, so the report says what to change first."""

from __future__ import annotations

import os
from pathlib import Path

from teleop.rt.loop_test import FAIL, OK, WARNING, grade_lateness, run_loop, worst
from teleop.rt.realtime import apply_realtime, restore_normal_scheduling
from teleop.rt.rt_preflight import Check, isolated_cpus, system_checks

PERIOD_NS = 1_000_000


def default_cpu(root: Path = Path("/")) -> int:
    """An isolated CPU the process may use, else the highest-numbered one it may use (the one a node would get
    with `isolcpus` set later)."""
    allowed = sorted(os.sched_getaffinity(0))
    isolated = [c for c in isolated_cpus(root) if c in allowed]
    return isolated[0] if isolated else allowed[-1]


def _loop_advice(checks: list[Check], grade: str) -> str:
    if grade == OK:
        return "the loop kept its deadlines"
    not_ok = {c.name for c in checks if c.grade != OK}
    causes = [text for name, text in (
        ("sched_fifo", "it ran without SCHED_FIFO"), ("kernel", "the kernel is not PREEMPT_RT"),
        ("isolated_cpus", "its CPU is shared with other tasks and interrupts"),
        ("cpu_governor", "the CPU frequency changes")) if name in not_ok]
    return ("likely causes, in order: " + "; ".join(causes) + " (fix the checks above, then rerun)" if causes else
            "late wakes on a tuned machine: look for SMIs, a busy interrupt on the loop's CPU (/proc/interrupts) and "
            "compare `cyclictest -m -p 80 -i 1000 -a CPU` on the same CPU")


def diagnose(seconds: float, priority: int = 80, cpu: int | None = None, realtime: bool = True) -> dict:
    """Run every check and the loop test for `seconds`; the report as a JSON-ready dict."""
    checks = system_checks(priority)
    cpu = default_cpu() if cpu is None else cpu
    report = apply_realtime(priority if realtime else None, lock_memory=realtime, cpus=(cpu,))
    try:
        result = run_loop(PERIOD_NS, max(1, round(seconds * 1e9 / PERIOD_NS)))
    finally:
        restore_normal_scheduling(report)
    grade = grade_lateness(result.lateness_ns, PERIOD_NS, result.missed_cycles)
    loop = {"seconds": seconds, "period_us": PERIOD_NS / 1e3, "elapsed_s": round(result.elapsed_ns / 1e9, 3),
            "scheduling": report.as_dict(), **grade.as_dict()}
    loop["message"] = "; ".join(grade.reasons + [_loop_advice(checks, grade.grade)])
    if not realtime:
        loop["message"] += " (ran with --no-rt: normal scheduling)"
    all_checks = [c.as_dict() for c in checks] + [{"name": "loop", "grade": grade.grade, "value": {
        "p50_us": grade.lateness_us_p50, "p99_us": grade.lateness_us_p99, "max_us": grade.lateness_us_max,
        "overruns": grade.overruns}, "message": loop["message"]}]
    overall = worst(c["grade"] for c in all_checks)
    return {"grade": overall, "ok": overall != FAIL, "checks": all_checks, "loop": loop,
            "next_steps": [f"{c['name']}: {c['message']}" for c in all_checks if c["grade"] != OK]}


def diagnosis_text(r: dict) -> str:
    marks = {OK: "ok     ", WARNING: "WARNING", FAIL: "FAIL   "}
    loop = r["loop"]
    lines = ["real-time preflight:"]
    for c in r["checks"][:-1]:
        lines.append(f"  {marks[c['grade']]} {c['name']:14s} {c['message']}")
    sched = loop["scheduling"]
    how = (f"SCHED_FIFO {sched['fifo_priority']}" if sched["fifo_priority"] else "normal scheduling") + \
        f", memory {'locked' if sched['memory_locked'] else 'not locked'}, CPU {sched['cpus']}"
    lines.append(f"  {marks[loop['grade']]} {'loop':14s} {loop['cycles']} cycles of {loop['period_us']:.0f} us "
                 f"({how}): lateness p50 {loop['lateness_us_p50']:.1f} us, p99 {loop['lateness_us_p99']:.1f} us, "
                 f"max {loop['lateness_us_max']:.1f} us; {loop['overruns']} overruns, {loop['missed_cycles']} "
                 f"cycles missed (slack {loop['slack_us']:.0f} us)")
    lines.append(f"                         {loop['message']}")
    for w in sched["warnings"]:
        lines.append(f"  warning: {w}")
    lines.append(f"grade: {r['grade']}" + ("" if r["grade"] == OK else
                                           f" ({len(r['next_steps'])} things to look at, above)"))
    return "\n".join(lines)
