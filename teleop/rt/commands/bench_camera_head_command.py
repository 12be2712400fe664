"""`teleop bench camera-head [--steps N] [--json]`: the camera head's share of the slave's cycle (core step,
the drives' read + write) and the HMD datagram's decode; the implementation is teleop/rt/bench_camera_head.py."""

from __future__ import annotations

import json

MIN_STEPS = 10000


def register(which) -> None:
    from teleop.rt.commands.bench import _integer_option

    c = which.add_parser("camera-head", help="camera head: core step, drives' read + write, HMD decode (p50/p99)")
    c.add_argument("--steps", type=_integer_option("--steps", f">= {MIN_STEPS}", lambda n: n >= MIN_STEPS),
                   default=MIN_STEPS, help=f"timed steps of each part (>= {MIN_STEPS}; default: {MIN_STEPS})")
    c.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")


def run(args) -> int:
    from teleop.rt.bench_camera_head import run as bench

    bar = None
    if not args.json:
        from teleop.rt.progress import ProgressBar

        bar = ProgressBar("camera-head")
    r = bench(args.steps, bar.update if bar is not None else None)
    if bar is not None:
        bar.close()
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"camera head over {r['steps']} steps (normal scheduling; head cycle every {r['cycle_divider']} cycles):")
    print(f"  core step        p50 {r['core_step_us_p50']:6.1f} us   p99 {r['core_step_us_p99']:6.1f} us   "
          f"max {r['core_step_us_max']:7.1f} us")
    print(f"  drives read+write p50 {r['hal_read_write_us_p50']:6.1f} us   p99 {r['hal_read_write_us_p99']:6.1f} us   "
          f"max {r['hal_read_write_us_max']:7.1f} us   (python-can virtual, in-process)")
    print(f"  HMD decode       p50 {r['hmd_decode_us_p50']:6.1f} us   p99 {r['hmd_decode_us_p99']:6.1f} us")
    print(f"  fixed work       p50 {r['platform_fixed_work_us_p50']:6.1f} us   p99 "
          f"{r['platform_fixed_work_us_p99']:6.1f} us   (the machine's own tail on constant work)")
    return 0 if r["drives_enabled"] else 1
