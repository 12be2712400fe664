"""`teleop bench loop`: our fixed-rate loop's lateness against cyclictest's, at the same priority on the same
CPU in the same run (DESIGN.md section 11: p99 ratio <= 1.5, no drift).

Both wake every period for the same number of cycles, in alternating rounds (ours first), with memory locked,
/dev/cpu_dma_latency held at 0 (cyclictest does that itself) and the gc frozen for ours; our step does nothing,
as cyclictest's thread does nothing, so both measure the wake-up alone. Lateness goes into the same 1 us bins
on both sides and the percentiles are read the same way. Drift: our loop's deadlines against the wall clock
(CLOCK_REALTIME) over the run, in cycles; a loop that slept relative to its wake-ups would lose the time of
every cycle's work and show here as a negative drift.
"""

from __future__ import annotations

import os
import time

from teleop.rt import cyclictest
from teleop.rt.clocks import MonotonicClock
from teleop.rt.fixed_rate_loop import FixedRateLoop
from teleop.rt.realtime import RealtimeSettings, restore_normal_scheduling, setup_realtime

PERIOD_NS = 1_000_000
HISTOGRAM_MAX_US = 10_000
BUDGET_RATIO_P99 = 1.5
BUDGET_DRIFT_CYCLES = 1.0  # |drift| below one cycle: the deadlines keep to the wall clock


class _DriftProbe:
    """The step: reads CLOCK_REALTIME at the wake-up of each cycle; keeps the first and the newest."""

    __slots__ = ("first", "last")

    def __init__(self):
        self.first = self.last = None

    def __call__(self, deadline_ns: int, wake_ns: int) -> None:
        # the wall-clock time of the deadline: now on the wall clock, less the time since the deadline
        mono = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
        wall_at_deadline = time.time_ns() - (mono - deadline_ns)
        if self.first is None:
            self.first = (deadline_ns, wall_at_deadline)
        self.last = (deadline_ns, wall_at_deadline)


def run_ours(cycles: int, wait: str, spin_ns: int) -> dict:
    probe = _DriftProbe()
    loop = FixedRateLoop(probe, PERIOD_NS, MonotonicClock(wait, spin_ns), histogram_max_us=HISTOGRAM_MAX_US)
    stats = loop.run(cycles)
    (d0, w0), (d1, w1) = probe.first, probe.last
    # grid slots the loop accounted for between its first and last cycle, against the wall clock's periods
    drift = (d1 - d0) / PERIOD_NS - (w1 - w0) / PERIOD_NS
    return {"stats": stats, "drift_cycles": drift,
            "slots": (d1 - d0) // PERIOD_NS, "executed": stats.cycles, "skipped": stats.missed_deadlines}


def run(seconds: float, priority: int, cpu: int, wait: str = "abstime", spin_ns: int = 0,
        require_rt: bool = False, rounds: int = 1) -> dict:
    """`seconds` of each, in `rounds` alternations (ours, then cyclictest's, `seconds / rounds` each time), so that
    a stretch when the shared machine is slow falls on both rather than on one."""
    cycles_per_round = max(1, round(seconds * 1e9 / PERIOD_NS / rounds))
    settings = RealtimeSettings(fifo_priority=priority, lock_memory=True, cpus=(cpu,), freeze_gc=True,
                                require=require_rt, cpu_dma_latency_us=0)
    stats, drift, ref, ref_error, dma_held = None, 0.0, None, None, True
    for _ in range(rounds):
        report = setup_realtime(settings)
        dma_held = dma_held and report.cpu_dma_latency is not None
        try:
            ours = run_ours(cycles_per_round, wait, spin_ns)
        finally:
            restore_normal_scheduling(report)  # cyclictest's own thread takes the priority and the QoS request next
        drift += ours["drift_cycles"]
        if stats is None:
            stats = ours["stats"]
        else:
            stats.merge(ours["stats"])
        if ref_error is None:
            try:
                hist = cyclictest.run(cycles_per_round, PERIOD_NS, priority if report.fifo_priority else None, cpu,
                                      HISTOGRAM_MAX_US, timeout_s=seconds / rounds * 3 + 30)
            except cyclictest.CyclictestError as exc:
                ref_error, ref = str(exc), None
            else:
                if ref is None:
                    ref = hist
                else:
                    ref.merge(hist)
    cycles = cycles_per_round * rounds
    lat = stats.lateness
    result = {
        "seconds": seconds, "rounds": rounds, "cycles": cycles, "period_ns": PERIOD_NS, "priority": report.fifo_priority,
        "cpu": cpu, "wait": wait, "spin_ns": spin_ns,
        "ours_p50_us": lat.percentile_us(50), "ours_p99_us": lat.percentile_us(99),
        "ours_p99_9_us": lat.percentile_us(99.9), "ours_max_us": lat.max_ns / 1000,
        "ours_execution_p50_us": stats.execution.percentile_us(50),
        "ours_overruns": stats.overruns, "ours_missed_deadlines": stats.missed_deadlines,
        "ours_longest_miss_run": stats.longest_miss_run,
        "cyclictest_p50_us": None, "cyclictest_p99_us": None, "cyclictest_p99_9_us": None, "cyclictest_max_us": None,
        "ratio_p99": None,
        "drift_cycles": round(drift, 3),  # summed over the rounds: ours ran `seconds` in all
        "realtime": report.as_dict(), "cpu_dma_latency_held": dma_held,
        "cyclictest_error": ref_error,
        "load_average": list(os.getloadavg()),
    }
    if ref is not None:
        result.update({"cyclictest_p50_us": ref.percentile_us(50), "cyclictest_p99_us": ref.percentile_us(99),
                       "cyclictest_p99_9_us": ref.percentile_us(99.9), "cyclictest_max_us": ref.max_ns / 1000})
        # whole-microsecond bins: a 0 us p99 counts as 1 us, so the ratio stays defined
        result["ratio_p99"] = round(result["ours_p99_us"] / max(result["cyclictest_p99_us"], 1.0), 3)
    result["within_budget"] = (result["ratio_p99"] is not None and result["ratio_p99"] <= BUDGET_RATIO_P99
                               and abs(result["drift_cycles"]) < BUDGET_DRIFT_CYCLES)
    return result


# --- the command line: `teleop bench loop` ------------------------------------------------------------------

def _default_cpu() -> int:
    return max(os.sched_getaffinity(0))


def add_parser(which) -> None:
    """Adds `loop` to `teleop bench`'s sub-benchmarks."""
    import argparse

    def number(option, kind, lo, hi):
        def parse(text):
            try:
                v = kind(text)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{option} = {text!r}: expected a number, allowed {lo} to {hi}") from None
            if not lo <= v <= hi:
                raise argparse.ArgumentTypeError(f"{option} = {text}: allowed {lo} to {hi}")
            return v
        return parse

    p = which.add_parser("loop", help="our loop's wake-up lateness against cyclictest's, same priority and CPU")
    p.add_argument("--seconds", type=number("--seconds", float, 0.1, 3600), default=20.0,
                   help="seconds of each of the two runs, ours then cyclictest's (0.1-3600; default: 20)")
    p.add_argument("--rounds", type=number("--rounds", int, 1, 100), default=4,
                   help="alternations of the two runs, each --seconds / --rounds long, so that a slow stretch of a "
                        "shared machine falls on both (1-100; default: 4)")
    p.add_argument("--priority", type=number("--priority", int, 1, 99), default=80,
                   help="SCHED_FIFO priority of both (1-99; default: 80, the nodes' default)")
    p.add_argument("--cpu", type=number("--cpu", int, 0, 4095), default=None,
                   help=f"the CPU both run on (default: the highest this process may use, now {_default_cpu()})")
    p.add_argument("--wait", choices=("abstime", "relative", "spin"), default="abstime",
                   help="how our loop waits: libc clock_nanosleep to the absolute deadline, time.sleep of the time "
                        "left, or an absolute sleep to --spin-us before the deadline then a busy-wait "
                        "(default: abstime)")
    p.add_argument("--spin-us", type=number("--spin-us", int, 1, 1000), default=50,
                   help="busy-wait margin of --wait spin, in us (1-1000; default: 50)")
    p.add_argument("--require-rt", action="store_true",
                   help="fail when SCHED_FIFO, mlockall or the CPU cannot be had (default: warn and go on)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")


def main(args) -> int:
    import json

    from teleop.errors import ConfigError

    cpu = _default_cpu() if args.cpu is None else args.cpu
    if cpu not in os.sched_getaffinity(0):
        raise ConfigError(f"--cpu = {cpu}: allowed one of the CPUs this process may use, {sorted(os.sched_getaffinity(0))}")
    spin_ns = args.spin_us * 1000 if args.wait == "spin" else 0
    r = run(args.seconds, args.priority, cpu, args.wait, spin_ns, args.require_rt, args.rounds)
    code = 1 if r["cyclictest_error"] else 0  # no reference, no comparison: the check could not be made
    if args.json:
        print(json.dumps(r))
        return code
    print(f"loop lateness, {r['cycles']} cycles of {r['period_ns'] // 1000} us each, ours and cyclictest's "
          f"alternating in {r['rounds']} rounds, "
          f"SCHED_FIFO {r['priority']} on CPU {r['cpu']} (load average {r['load_average'][0]:.1f}):")
    print(f"  ours ({r['wait']})  p50 {r['ours_p50_us']:6.0f} us  p99 {r['ours_p99_us']:6.0f} us  "
          f"p99.9 {r['ours_p99_9_us']:6.0f} us  max {r['ours_max_us']:8.1f} us   overruns {r['ours_overruns']} "
          f"({r['ours_missed_deadlines']} deadlines skipped, longest run {r['ours_longest_miss_run']})")
    if r["cyclictest_error"]:
        print(f"  cyclictest: {r['cyclictest_error']}")
    else:
        print(f"  cyclictest      p50 {r['cyclictest_p50_us']:6.0f} us  p99 {r['cyclictest_p99_us']:6.0f} us  "
              f"p99.9 {r['cyclictest_p99_9_us']:6.0f} us  max {r['cyclictest_max_us']:8.1f} us")
        print(f"  p99 ratio {r['ratio_p99']:.2f} (budget <= {BUDGET_RATIO_P99})")
    print(f"  drift against the wall clock {r['drift_cycles']:+.3f} cycles (budget: less than one)")
    for w in r["realtime"]["warnings"]:
        print(f"  warning: {w}")
    print("  within budget" if r["within_budget"] else "  OVER BUDGET" if not r["cyclictest_error"] else "  not compared")
    return code
