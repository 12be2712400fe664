"""The `teleop bench video [--seconds S] [--codec C] [--json]` sub-bench: its options and its output
(teleop/rt/bench_video.py measures)."""

from __future__ import annotations

import json
from pathlib import Path

from teleop.rt.commands.options import number_option


def register(which) -> None:
    from teleop.rt.commands.video import DEFAULT_VIDEO_CONFIG

    v = which.add_parser("video", help="camera streams on loopback: capture-to-display latency, lost frames, fps")
    v.add_argument("--config", type=Path, default=DEFAULT_VIDEO_CONFIG,
                   help=f"video config whose streams are measured, with test sources (default: {DEFAULT_VIDEO_CONFIG})")
    v.add_argument("--seconds", type=number_option("--seconds", 2, 3600), default=10.0,
                   help="length of the run after start-up [s] (2-3600, default 10)")
    v.add_argument("--codec", choices=("h264", "mjpeg"), default=None,
                   help="every stream with this codec (default: each stream's own)")
    v.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")


def run(args) -> int:
    from teleop.rt.bench_video import run as measure
    from teleop.rt.commands.video import load_video_config

    r = measure(load_video_config(args.config), args.seconds, codec=args.codec, progress=not args.json)
    if args.json:
        print(json.dumps(r))
        return 0 if r["within_budget"] else 1
    print(f"video on loopback, {r['seconds']:g} s, test sources, no window; latency = capture to the display element, "
          f"the first {r['warmup_s']:g} s left out:")
    for name, s in r["streams"].items():
        print(f"  {name:8s} {s['codec']:5s} {s['width']}x{s['height']}@{s['fps_configured']}  latency p50 "
              f"{s['latency_ms_p50']} ms  p99 {s['latency_ms_p99']} ms  max {s['latency_ms_max']} ms   "
              f"{s['fps']} fps  {s['frames']} of {s['frames_sent']} frames shown, {s['frames_lost']} lost")
    for problem in r["problems"]:
        print(f"  problem: {problem}")
    print(f"  within budget (p99 <= {r['budget_latency_ms_p99']:g} ms)" if r["within_budget"]
          else f"  OVER BUDGET (p99 <= {r['budget_latency_ms_p99']:g} ms) or a stream failed")
    return 0 if r["within_budget"] else 1
