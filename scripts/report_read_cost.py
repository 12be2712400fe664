"""How long a demo's report takes to read its recordings: `read_channels` of each node recording (the topics
`build_cycle_record` needs from that side) and `build_cycle_record` itself, in seconds and per cycle.

    .venv/bin/python scripts/report_read_cost.py MASTER.mcap SLAVE.mcap [TRUTH_SLAVE.npz]

Wall-clock time of one call each (time.perf_counter), printed as one JSON object; without the truth file
build_cycle_record is not timed. A lockstep's recording.mcap holds both sides' channels: give it twice.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from teleop.rt import demo_metrics


def wanted_topics() -> dict[str, set[str]]:
    """side -> the topics build_cycle_record reads from that side's recording."""
    wanted: dict[str, set[str]] = {"master": set(), "slave": {"/slave/joint_state"}}
    for side, topic, _ in demo_metrics.FROM_RECORDINGS.values():
        wanted[side].add(topic)
    return wanted


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("master", type=Path)
    parser.add_argument("slave", type=Path)
    parser.add_argument("truth_slave", type=Path, nargs="?")
    args = parser.parse_args()
    out = {}
    for side, topics in wanted_topics().items():
        t0 = time.perf_counter()
        channels = demo_metrics.read_channels(getattr(args, side), topics)
        seconds = time.perf_counter() - t0
        cycles = len(channels[f"/{side}/joint_state"]["log_time_ns"])
        out[f"read_channels_{side}"] = {"s": round(seconds, 3), "cycles": cycles,
                                        "us_per_cycle": round(seconds / max(cycles, 1) * 1e6, 1)}
    if args.truth_slave:
        t0 = time.perf_counter()
        rec = demo_metrics.build_cycle_record({"master": args.master, "slave": args.slave}, args.truth_slave, {})
        seconds = time.perf_counter() - t0
        out["build_cycle_record"] = {"s": round(seconds, 3), "rows": rec.n_cycles,
                                     "us_per_row": round(seconds / max(rec.n_cycles, 1) * 1e6, 1)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
