"""The `teleop bench link [--seconds S] [--json]` sub-bench: its options and its output (teleop/rt/bench_link.py
measures)."""

from __future__ import annotations

import json

from teleop.rt.commands.options import number_option


def register(which) -> None:
    b = which.add_parser("link", help="link round trip between two processes on loopback vs a raw UDP ping-pong")
    b.add_argument("--seconds", type=number_option("--seconds", 2, 3600), default=30.0,
                   help="length of the run [s] (2-3600, default 30)")
    b.add_argument("--hmac", action="store_true",
                   help="sign with HMAC-SHA256 (a random key for the run) instead of CRC-32 (default: CRC-32)")
    b.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")


def run(args) -> int:
    from teleop.rt.bench_link import run as measure

    r = measure(args.seconds, hmac=args.hmac)
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"link round trip on loopback, {r['cycles']} cycles, each one ping-pong of our packets ({r['packet_bytes'][0]} / "
          f"{r['packet_bytes'][1]} bytes, {r['tag']}) and one raw UDP ping-pong of the same sizes, at 1 kHz:")
    print(f"  link    p50 {r['rtt_p50_us']} us  p99 {r['rtt_p99_us']} us  max {r['rtt_max_us']} us  (from the echo)")
    print(f"  raw UDP p50 {r['raw_udp_rtt_p50_us']} us  p99 {r['raw_udp_rtt_p99_us']} us  max {r['raw_udp_rtt_max_us']} us")
    print(f"  ratio p50 {r['ratio_p50']} (budget <= {r['budget_ratio_p50']}), lost {r['lost']} (link {r['lost_link']}, "
          f"raw {r['lost_raw']})")
    print("  within budget" if r["within_budget"] else "  OVER BUDGET")
    return 0
