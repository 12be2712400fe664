"""`teleop stability-map`: stable or not over the link's delay and the environment's stiffness, with and without
the passivity layer, from the lockstep simulation (teleop/rt/stability_map.py); writes a PNG."""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

from teleop.errors import ConfigError
from teleop.rt.commands.options import add_config_file_options

DEFAULT_DELAYS_MS = "0,10,50,200"
DEFAULT_STIFFNESS = "500,5000,50000"
DEFAULT_DURATION_S = 4.2
DEFAULT_OUT = Path("runs/stability_map.png")
PUSH_N = 12.0


def _numbers(option: str, text: str, lo: float, hi: float) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) and lo <= v <= hi for v in values) or len(set(values)) != len(values):
        raise ConfigError(f"{option} = {text!r}: allowed a comma-separated list of distinct numbers in [{lo:g}, {hi:g}]")
    return sorted(values)


def register(sub) -> None:
    p = sub.add_parser("stability-map", help="contact stability over link delay and stiffness, with and without "
                                             "the passivity layer (simulation; writes a PNG)")
    p.add_argument("--delays-ms", default=DEFAULT_DELAYS_MS,
                   help=f"network latencies each way [ms], comma-separated (default: {DEFAULT_DELAYS_MS})")
    p.add_argument("--stiffness", default=DEFAULT_STIFFNESS,
                   help=f"the cone's stiffness values k_e [N/m], comma-separated (default: {DEFAULT_STIFFNESS})")
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION_S,
                   help=f"simulated seconds of each cone touch (default: {DEFAULT_DURATION_S})")
    p.add_argument("--jobs", type=int, default=None,
                   help="runs at once, one process each (default: the CPUs this process may use, at most 2)")
    add_config_file_options(p)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"the PNG to write (default: {DEFAULT_OUT})")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    p.set_defaults(func=run)


def _cell(job):
    from teleop.rt.stability_map import run_cell

    master, slave, sim, cell, duration = job
    return run_cell(master, slave, sim, cell, duration, PUSH_N)


def run(args) -> int:
    import multiprocessing as mp

    from teleop.rt.config import load_master_config, load_slave_config, read_toml
    from teleop.rt.output_paths import output_figure
    from teleop.rt.progress import ProgressBar
    from teleop.rt.stability_map import Cell, plot
    from teleop.schema import build
    from teleop.sim_hw.sim_config import SimConfig

    delays = _numbers("--delays-ms", args.delays_ms, 0.0, 1000.0)
    stiffnesses = _numbers("--stiffness", args.stiffness, 1.0, 1e7)
    if not (math.isfinite(args.duration) and 3.0 <= args.duration <= 60.0):
        raise ConfigError(f"--duration = {args.duration!r}: allowed 3 to 60 s (the press begins at ~2.3 s)")
    cpus = len(os.sched_getaffinity(0))
    jobs = args.jobs if args.jobs is not None else min(2, cpus)
    if not 1 <= jobs <= 64:
        raise ConfigError(f"--jobs = {jobs}: allowed 1 to 64")
    output_figure(args.out)  # before the runs: a path that cannot be written is said at once
    master, slave = load_master_config(args.master), load_slave_config(args.slave)
    sim = build(SimConfig, read_toml(args.sim) if args.sim.exists() else {}, str(args.sim))
    cells = [Cell(d, k, on) for on in (False, True) for k in stiffnesses for d in delays]
    work = [(master, slave, sim, c, args.duration) for c in cells]
    bar = ProgressBar("stability map (runs)")
    rows = []
    bar.update(0, len(work))
    with mp.get_context("fork").Pool(jobs) as pool:
        for row in pool.imap(_cell, work):
            rows.append(row)
            bar.update(len(rows), len(work))
    bar.close()
    plot(rows, delays, stiffnesses, args.out)
    result = {"delays_ms": delays, "stiffness_n_per_m": stiffnesses, "duration_s": args.duration, "push_n": PUSH_N,
              "cells": rows, "png": str(args.out)}
    if args.json:
        print(json.dumps(result))
        return 0
    for on in (False, True):
        print(f"{'with' if on else 'without'} the passivity layer (verdict per delay {', '.join(f'{d:g}' for d in delays)} ms):")
        for k in stiffnesses:
            line = [r["verdict"] for d in delays for r in rows if r["passivity"] == on
                    and r["stiffness_n_per_m"] == k and r["delay_ms"] == d]
            print(f"  k_e {k:8.3g} N/m: {', '.join(line)}")
    print(f"plot: {args.out}", file=sys.stdout)
    return 0
