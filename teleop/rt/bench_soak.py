"""`teleop bench soak [--minutes M] [--json]`: the real-time demo (teleop.rt.demo_run) for M minutes, watching
each node's resident memory.

RSS is VmRSS of /proc/PID/status, sampled every SAMPLE_S: `start` is the first sample once the master has
engaged (start-up done, the recorder process forked, the gc frozen), `end` the last one before the stop.
Budget (DESIGN.md section 11): RSS <= 150 MB per node and flat (end - start <= FLAT_MB), records == cycles
on both nodes. Exit code 1 when the run failed or a budget is missed; the keys say which.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from teleop.rt.demo_setup import SIDES

RSS_BUDGET_MB = 150.0
FLAT_MB = 5.0  # allowed growth over the run: the recorder's ring and the link's statistics are preallocated
SAMPLE_S = 1.0
SCENARIO = "exploration"  # its end holds still: the soak goes on after the script, the operator at rest


def rss_mb(pid: int) -> float | None:
    """VmRSS of a process [MB] (None once it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        return None
    return None


class RssSampler:
    """on_tick for run_demo: the nodes' RSS every SAMPLE_S; `first` and `last` per side."""

    def __init__(self, progress=None, total_s: float = 0.0):
        self.first: dict[str, float] = {}
        self.last: dict[str, float] = {}
        self.peak: dict[str, float] = {}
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
            v = rss_mb(pids[side]) if side in pids else None
            if v is None:
                continue
            self.first.setdefault(side, v)
            self.last[side] = v
            self.peak[side] = max(self.peak.get(side, 0.0), v)


def run(minutes: float, out: Path, progress=None) -> dict:
    from teleop.rt.demo_report import build_report
    from teleop.rt.demo_run import run_demo
    from teleop.rt.demo_setup import prepare
    from teleop.sim_hw.scenarios import SCENARIOS

    duration = minutes * 60.0
    files = prepare(out)
    sampler = RssSampler(progress, duration)
    t0 = time.monotonic()
    result = run_demo(files, SCENARIO, duration, on_tick=sampler)
    report = build_report(result, SCENARIOS[SCENARIO], duration)
    rss = {side: {"start": _round(sampler.first.get(side)), "end": _round(sampler.last.get(side)),
                  "peak": _round(sampler.peak.get(side))} for side in SIDES}
    overruns = {side: (report["loop"].get(side) or {}).get("overruns") for side in SIDES}
    failures = list(report["failures"])
    for side in SIDES:
        r = rss[side]
        if r["peak"] is None:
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
        "loop": report["loop"],
        "link": report["link"],
        "budget_rss_mb": RSS_BUDGET_MB,
        "budget_flat_mb": FLAT_MB,
        "processes": report["processes"],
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
                  f"<= {RSS_BUDGET_MB:g} MB, growth <= {FLAT_MB:g} MB), overruns {result['overruns_by_node'][side]}")
        print(f"  records {result['records']} of {result['cycles']} cycles; files in {result['out']}")
        for f in result["failures"]:
            print(f"  failed: {f}")
    return 1 if result["failures"] else 0
