"""`teleop bench canbus [--interface NAME] [--buses N] [--json]`: one CAN side's bus traffic between two
processes (round trip and the host's read + write per cycle), or with --transport the CAN transport against its
simulators; the implementation is teleop/rt/bench_canbus.py."""

from __future__ import annotations


def register(which) -> None:
    from teleop.rt.bench_canbus import add_arguments

    c = which.add_parser("canbus", help="CAN bus between processes: round trip, read + write per cycle, per frame")
    add_arguments(c)


def run(args) -> int:
    from teleop.rt.bench_canbus import run_args

    return run_args(args)
