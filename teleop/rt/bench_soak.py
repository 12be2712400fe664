"""`teleop bench soak [--minutes M] [--json]`: the real-time demo (teleop.rt.demo_run) for M minutes, watching
each node's resident memory.

RSS is VmRSS of /proc/PID/status, sampled every SAMPLE_S (teleop.rt.proc_stats): `start` is the first sample
once the master has engaged (start-up done, the recorder process forked, the gc frozen), `end` the last one
before the stop, `growth_mb_per_h` the slope of a line through the samples after the first minute; `cpu_percent`
is utime + stime of /proc/PID/stat between the first and last sample, in % of one CPU. The same for each node's
recorder process (`recorder`: the node's forked child), which the node's RSS budget does not include. Every sample
goes to DIR/logs/soak_processes.csv.
Budget (DESIGN.md section 11): RSS <= 150 MB per node and flat (end - start <= FLAT_MB), records == cycles
on both nodes. Exit code 1 when the run failed or a budget is missed; the keys say which.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from teleop.rt.demo_setup import SIDES
from teleop.rt.proc_stats import cpu_s, forked_children, rss_mb

RSS_BUDGET_MB = 150.0
FLAT_MB = 5.0  # allowed growth over the run: the recorder's ring and the link's statistics are preallocated
SAMPLE_S = 1.0
SCENARIO = "exploration"  # its end holds still: the soak goes on after the script, the operator at rest


class ProcessSampler:
    """on_tick for run_demo: every SAMPLE_S, each node's RSS and CPU time and its recorder's (the node's forked
    child, found at the first sample); `series[name]` is [(elapsed_s, rss_mb, cpu_s)] for name a side or
    "<side> recorder"."""

    def __init__(self, progress=None, total_s: float = 0.0):
        self.series: dict[str, list[tuple[float, float, float]]] = {}
        self._recorder_pid: dict[str, int] = {}
        self._next = 0.0
        self._progress = progress
        self._total_s = total_s

    def __call__(self, elapsed_s: float, pids: dict[str, int]) -> None:
        if self._progress is not None:
            self._progress(elapsed_s, self._total_s)
        if elapsed_s < self._next:
            return
        self._next = elapsed_s + SAMPLE_S
        for side in SIDES:
            if side not in pids:
                continue
            if side not in self._recorder_pid:
                children = forked_children(pids[side])
                if children:
                    self._recorder_pid[side] = children[0]
            for name, pid in ((side, pids[side]), (f"{side} recorder", self._recorder_pid.get(side))):
                rss, cpu = (None, None) if pid is None else (rss_mb(pid), cpu_s(pid))
                if rss is not None and cpu is not None:
                    self.series.setdefault(name, []).append((elapsed_s, rss, cpu))

    def write_csv(self, path: Path) -> None:
        """Every sample: process, elapsed_s, rss_mb, cpu_s (to see where a growth happens)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w") as f:
            f.write("process,elapsed_s,rss_mb,cpu_s\n")
            for name, samples in self.series.items():
                f.writelines(f"{name},{t:.2f},{rss:.2f},{cpu:.2f}\n" for t, rss, cpu in samples)

    def summary(self, name: str) -> dict:
        """RSS start, end, peak [MB], the growth per hour of a line fitted to the samples after the first minute
        (start-up's own growth left out) and the CPU share between the first and last sample [% of one CPU]."""
        s = self.series.get(name, [])
        if not s:
            return {"start": None, "end": None, "peak": None, "growth_mb_per_h": None, "cpu_percent": None}
        t = np.array([x[0] for x in s])
        rss = np.array([x[1] for x in s])
        late = t >= t[0] + 60.0
        slope = np.polyfit(t[late], rss[late], 1)[0] * 3600.0 if late.sum() >= 10 else None
        span = t[-1] - t[0]
        cpu = 100.0 * (s[-1][2] - s[0][2]) / span if span > 0 else None
        return {"start": _round(rss[0]), "end": _round(rss[-1]), "peak": _round(rss.max()),
                "growth_mb_per_h": _round(slope), "cpu_percent": _round(cpu)}


def run(minutes: float, out: Path, progress=None) -> dict:
    from teleop.rt.demo_report import build_report
    from teleop.rt.demo_run import run_demo
    from teleop.rt.demo_setup import prepare
    from teleop.sim_hw.scenarios import SCENARIOS

    duration = minutes * 60.0
    files = prepare(out)
    sampler = ProcessSampler(progress, duration)
    t0 = time.monotonic()
    result = run_demo(files, SCENARIO, duration, on_tick=sampler, keep_signal_handlers=True)
    try:  # a signal while the report is made only asks again
        report = build_report(result, SCENARIOS[SCENARIO], duration)
        sampler.write_csv(Path(report["out"]) / "logs" / "soak_processes.csv")
    finally:
        result.restore_signals()
    rss = {side: sampler.summary(side) for side in SIDES}
    recorders = {side: sampler.summary(f"{side} recorder") for side in SIDES}
    overruns = {side: (report["loop"].get(side) or {}).get("overruns") for side in SIDES}
    failures = list(report["failures"])
    for side in SIDES:
        r = rss[side]
        if r["peak"] is None:
            if result.stop_signal is None:  # a soak stopped before its first sample has none to give
                failures.append(f"rss of the {side}: never sampled")
            continue
        if r["peak"] > RSS_BUDGET_MB:
            failures.append(f"rss of the {side}: peak {r['peak']} MB > {RSS_BUDGET_MB:g} MB")
        if r["end"] - r["start"] > FLAT_MB:
            failures.append(f"rss of the {side}: grew {r['end'] - r['start']:.1f} MB (> {FLAT_MB:g} MB) "
                            f"from {r['start']} to {r['end']} MB")
    rec = report["recording"]
    return {
        "minutes": minutes,
        "wall_s": round(time.monotonic() - t0, 1),
        "rss_mb": rss,
        "overruns": sum(v for v in overruns.values() if v is not None),
        "overruns_by_node": overruns,
        "records": rec["records"],
        "cycles": rec["cycles"],
        "recording": {side: rec.get(side) for side in SIDES},
        "recorder": recorders,
        "loop": report["loop"],
        "link": report["link"],
        "budget_rss_mb": RSS_BUDGET_MB,
        "budget_flat_mb": FLAT_MB,
        "processes": report["processes"],
        "placement": report.get("placement"),
        "interrupted": report.get("interrupted"),  # Ctrl-C / SIGTERM ended it early: the figures are of what ran
        "failures": failures,
        "out": report["out"],
    }


def _round(v):
    return None if v is None else round(v, 1)


def add_parser(which) -> None:
    """Adds `soak` to `teleop bench`'s sub-benchmarks."""
    import argparse

    def minutes(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--minutes = {text!r}: expected a number, allowed 0.1 to 1440") from None
        if not 0.1 <= v <= 1440:
            raise argparse.ArgumentTypeError(f"--minutes = {text}: allowed 0.1 to 1440")
        return v

    p = which.add_parser("soak", help="the real-time demo for M minutes: each node's RSS, overruns, records")
    p.add_argument("--minutes", type=minutes, default=10.0, help="minutes of the run (0.1-1440; default: 10)")
    p.add_argument("--out", type=Path, default=Path("runs") / "soak", metavar="DIR",
                   help="folder of the run's recordings and logs (default: runs/soak)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")


def main(args) -> int:
    bar = None
    progress = None
    if not args.json:
        from teleop.rt.progress import ProgressBar

        print(f"bench soak: the real-time demo ({SCENARIO}) for {args.minutes:g} min", flush=True)
        bar = ProgressBar("soak", period_s=1.0)
        progress = lambda elapsed, total: bar.update(int(elapsed), int(total))  # noqa: E731
    try:
        result = run(args.minutes, args.out, progress)
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        print(json.dumps(result))
    else:
        for side in SIDES:
            r = result["rss_mb"][side]
            print(f"  {side}: rss {r['start']} MB at the start, {r['end']} MB at the end (peak {r['peak']}; budget "
                  f"<= {RSS_BUDGET_MB:g} MB, growth <= {FLAT_MB:g} MB; {r['growth_mb_per_h']} MB/h after the first "
                  f"minute), CPU {r['cpu_percent']} %, overruns {result['overruns_by_node'][side]}")
            r = result["recorder"][side]
            print(f"    its recorder process: rss {r['start']} -> {r['end']} MB ({r['growth_mb_per_h']} MB/h), "
                  f"CPU {r['cpu_percent']} % of one CPU")
        print(f"  records {result['records']} of {result['cycles']} cycles; files in {result['out']}")
        if result["interrupted"]:
            stop = result["interrupted"]
            print(f"  stopped early by {stop['signal']} after {stop['after_s']:.0f} s of {args.minutes:g} min")
        for f in result["failures"]:
            print(f"  failed: {f}")
    import signal

    from teleop.rt.signal_exit import exit_code

    stop = result["interrupted"]  # ended by a signal: after the report, the process ends by it (130, 143)
    return exit_code(1 if result["failures"] else 0, None if stop is None else signal.Signals[stop["signal"]])
