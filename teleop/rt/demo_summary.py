"""The figures of a real-time demo run from its nodes' reports: `loop`, `link` and `recording` of the demo's
report (and `teleop demo --json`).

- loop: each node's lateness p50/p99/max [us], overruns (cycles that ran past the next deadline) and missed
  deadlines (the periods those overruns skipped: cycles + missed deadlines = the periods the node ran), as the
  node measured them; its cycle's p50/p99 [us] and each phase of it (`phases`: p50/p99/max/mean per phase).
- link: the round trip as each side measures it (every packet echoes the peer's newest seq, so both sides get
  it); the demo gives the worse side's p50 and p99, the lower success rate (over the last 100 cycles at the
  end) and the packets lost by both together.
- warnings: one line per node that missed more than OVERLOAD_FRACTION of its deadlines (the machine could not
  run the demo's processes at their rate: its figures are not the system's), with the machine's CPU count.
- recording: the records written and the cycles run, summed over both nodes, with each node's own pair;
  `mismatch` names the nodes whose records differ from their cycles (a normal run has none).
"""

from __future__ import annotations

import math

OVERLOAD_FRACTION = 0.05  # missed deadlines above this share of a node's periods: the run is not at its rate
LOOP_KEYS = ("lateness_p50_us", "lateness_p99_us", "lateness_max_us", "overruns", "missed_deadlines")


def _num(v):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def loop_summary(reports: dict[str, dict]) -> dict:
    """Per node LOOP_KEYS, with the cycle's p50 / p99 and where it went (`phases`, teleop.rt.cycle_phases)."""
    out = {}
    for side, r in sorted(reports.items()):
        loop = r.get("loop", {})
        out[side] = {k: _num(loop.get(k)) for k in LOOP_KEYS}
        out[side].update({k: _num(loop.get(k)) for k in ("cycle_us_p50", "cycle_us_p99")})
        out[side]["phases"] = loop.get("phases") or {}
    return out


def link_summary(reports: dict[str, dict]) -> dict:
    links = [r.get("link", {}) for r in reports.values()]
    values = lambda key: [v for v in (_num(link.get(key)) for link in links) if v is not None]  # noqa: E731
    p50, p99, rate, lost = values("rtt_p50_us"), values("rtt_p99_us"), values("success_rate"), values("lost")
    return {"rtt_p50_us": max(p50) if p50 else None, "rtt_p99_us": max(p99) if p99 else None,
            "success_rate": min(rate) if rate else None, "lost": int(sum(lost)) if lost else None}


def recording_summary(reports: dict[str, dict]) -> dict:
    per = {side: {"records": r.get("recording", {}).get("records"), "cycles": r.get("recording", {}).get("cycles"),
                  "path": r.get("recording", {}).get("path"), "dropped": r.get("recording", {}).get("dropped"),
                  "backlog_max": r.get("recording", {}).get("backlog_max"),
                  "loss_reason": r.get("recording", {}).get("loss_reason") or "",
                  "black_boxes": list(r.get("recording", {}).get("black_boxes") or [])}
           for side, r in sorted(reports.items())}
    complete = all(p["records"] is not None and p["cycles"] is not None for p in per.values()) and bool(per)
    return {"records": sum(p["records"] for p in per.values()) if complete else None,
            "cycles": sum(p["cycles"] for p in per.values()) if complete else None,
            "mismatch": [s for s, p in per.items() if p["records"] is None or p["records"] != p["cycles"]],
            **per}


def overload_warnings(loop: dict, recording: dict, cpus: int | None) -> list[str]:
    """A line per node of `loop` (loop_summary) whose missed deadlines exceed OVERLOAD_FRACTION of its periods
    (its cycles, from `recording`, plus the deadlines missed), naming the share and the machine's CPU count."""
    out = []
    for side, lp in loop.items():
        missed, cycles = lp.get("missed_deadlines"), (recording.get(side) or {}).get("cycles")
        if missed is None or cycles is None or cycles + missed <= 0:
            continue
        share = missed / (cycles + missed)
        if share > OVERLOAD_FRACTION:
            out.append(f"the {side} node missed {100 * share:.0f} % of its deadlines ({missed} of {cycles + missed} "
                       f"periods): this machine ({cpus or '?'} CPUs) did not run the demo's processes at their rate, "
                       f"so its figures are not the system's (README, \"The real-time demo\")")
    return out
