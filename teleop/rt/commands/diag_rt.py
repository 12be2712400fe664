"""`teleop diag rt [--seconds S] [--json]`: is this machine fit for a 1 kHz node? Exit 0 ok or warning, 1 fail."""

from __future__ import annotations

import argparse
import json
import math
import os

from teleop.errors import ConfigError

EXIT_CHECK_FAILED = 1
MIN_SECONDS, MAX_SECONDS = 0.1, 3600.0

_EXAMPLE = """checks: PREEMPT_RT kernel, SCHED_FIFO and mlockall permitted (tried, then undone), CPU governor,
isolated CPUs, real-time throttling; then a 1 kHz loop on absolute CLOCK_MONOTONIC deadlines under
SCHED_FIFO on one CPU, its wake lateness graded against the 1 ms budget.

example:
  teleop diag rt                 # 10 s loop test, human-readable
  teleop diag rt --seconds 60 --json
  teleop diag rt --cyclictest    # and the machine's own lateness, from cyclictest on the same CPU

exit 0: ok or warnings only; 1: a check failed (the messages say what to change); 2: a bad option, or
--cyclictest without a working cyclictest."""


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seconds = {text!r}: expected a number, allowed "
                                         f"{MIN_SECONDS:g} to {MAX_SECONDS:g}") from None
    if not (math.isfinite(value) and MIN_SECONDS <= value <= MAX_SECONDS):
        raise argparse.ArgumentTypeError(f"--seconds = {text}: allowed {MIN_SECONDS:g} to {MAX_SECONDS:g} "
                                         "(percentiles need 100 cycles)")
    return value


def _priority(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= 99:
        raise argparse.ArgumentTypeError(f"--priority = {text!r}: allowed an integer 1 to 99")
    return value


def register(sub) -> None:
    p = sub.add_parser("rt", help="real-time preflight: kernel, privileges, governor, isolated CPUs, 1 kHz loop test",
                       epilog=_EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=_seconds, default=10.0,
                   help=f"length of the loop test ({MIN_SECONDS:g} to {MAX_SECONDS:g}; default: 10)")
    p.add_argument("--priority", type=_priority, default=80, help="SCHED_FIFO priority tried and used (1-99; default: 80)")
    p.add_argument("--cpu", type=int, default=None,
                   help="CPU of the loop test (default: the first isolated CPU, else the highest-numbered one allowed)")
    p.add_argument("--no-rt", action="store_true",
                   help="run the loop under normal scheduling, to compare (default: SCHED_FIFO and locked memory)")
    p.add_argument("--cyclictest", action="store_true",
                   help="then run cyclictest (rt-tests) as long on the same CPU and priority and compare p99s "
                        "(default: off)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    p.set_defaults(func=run)


def run(args) -> int:
    from teleop.rt.rt_diag import diagnose, diagnosis_text

    allowed = sorted(os.sched_getaffinity(0))
    if args.cpu is not None and args.cpu not in allowed:
        raise ConfigError(f"--cpu = {args.cpu}: allowed one of this process's CPUs {allowed}")
    report = diagnose(args.seconds, args.priority, args.cpu, realtime=not args.no_rt, cyclictest=args.cyclictest)
    print(json.dumps(report) if args.json else diagnosis_text(report))
    return 0 if report["ok"] else EXIT_CHECK_FAILED
