"""`teleop diag rt`: the system checks, then the 1 kHz loop test set up as a node is (SCHED_FIFO, locked memory,
one CPU), graded together. The overall grade is the worst of all; `next_steps` are the messages of every check
that is not ok, so the report says what to change first."""

from __future__ import annotations

import os
from pathlib import Path

from teleop.rt.loop_test import FAIL, OK, WARN_P99_NS, WARNING, grade_lateness, run_loop, worst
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


def compare_cyclictest(loop_p99_us: float, machine: dict) -> dict:
    """The loop's p99 against cyclictest's on the same CPU and priority: a warning when the loop adds more than
    the budget ratio allows and is above the warning bound (two excellent figures are never a warning)."""
    from teleop.rt.cyclictest import P99_RATIO_BUDGET

    ratio = loop_p99_us / max(machine["p99_us"], 1)
    grade = WARNING if ratio > P99_RATIO_BUDGET and loop_p99_us > WARN_P99_NS / 1e3 else OK
    message = (f"cyclictest p99 {machine['p99_us']} us (max {machine['max_us']} us) on the same CPU and priority "
               f"right after: the loop's p99 is {ratio:.2f}x that (budget {P99_RATIO_BUDGET}x)")
    if grade != OK:
        message += ("; the Python loop adds lateness of its own (look for other threads, gc, a busy interpreter), "
                    "unless the machine changed between the two runs: on a shared machine rerun before concluding")
    elif ratio <= P99_RATIO_BUDGET:
        message += "; the lateness is the machine's, not the loop's"
    return {"name": "cyclictest", "grade": grade, "value": {**machine, "p99_ratio": round(ratio, 3)},
            "message": message}


def diagnose(seconds: float, priority: int = 80, cpu: int | None = None, realtime: bool = True,
             cyclictest: bool = False) -> dict:
    """Run every check and the loop test for `seconds` (and cyclictest after it, if asked); the report as a
    JSON-ready dict."""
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
    if cyclictest:
        from teleop.rt.cyclictest import run_cyclictest

        all_checks.append(compare_cyclictest(grade.lateness_us_p99, run_cyclictest(seconds, priority, cpu)))
    overall = worst(c["grade"] for c in all_checks)
    return {"grade": overall, "ok": overall != FAIL, "checks": all_checks, "loop": loop,
            "next_steps": [f"{c['name']}: {c['message']}" for c in all_checks if c["grade"] != OK]}


def diagnosis_text(r: dict) -> str:
    marks = {OK: "ok     ", WARNING: "WARNING", FAIL: "FAIL   "}
    loop = r["loop"]
    lines = ["real-time preflight:"]
    for c in [c for c in r["checks"] if c["name"] not in ("loop", "cyclictest")]:
        lines.append(f"  {marks[c['grade']]} {c['name']:14s} {c['message']}")
    sched = loop["scheduling"]
    how = (f"SCHED_FIFO {sched['fifo_priority']}" if sched["fifo_priority"] else "normal scheduling") + \
        f", memory {'locked' if sched['memory_locked'] else 'not locked'}, CPU {sched['cpus']}"
    lines.append(f"  {marks[loop['grade']]} {'loop':14s} {loop['cycles']} cycles of {loop['period_us']:.0f} us "
                 f"({how}): lateness p50 {loop['lateness_us_p50']:.1f} us, p99 {loop['lateness_us_p99']:.1f} us, "
                 f"max {loop['lateness_us_max']:.1f} us; {loop['overruns']} overruns, {loop['missed_cycles']} "
                 f"cycles missed (slack {loop['slack_us']:.0f} us)")
    lines.append(f"                         {loop['message']}")
    for c in [c for c in r["checks"] if c["name"] == "cyclictest"]:
        lines.append(f"  {marks[c['grade']]} {'cyclictest':14s} {c['message']}")
    for w in sched["warnings"]:
        lines.append(f"  warning: {w}")
    lines.append(f"grade: {r['grade']}" + ("" if r["grade"] == OK else
                                           f" ({len(r['next_steps'])} things to look at, above)"))
    return "\n".join(lines)
