"""What a side's core adds to its pipeline per cycle (state machine, loss policy, velocity estimate, message,
telemetry record): a lockstep run of the exploration scenario with each core's step and, inside it, its
pipeline's step timed, so that the machine's load hits both alike. Run from the clone's root:

    .venv/bin/python scripts/core_step_cost.py [--cycles N]

Prints per side the median [us] of the core step, of the pipeline step inside it, and of their difference.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from teleop.rt.config import load_master_config, load_slave_config, read_toml
from teleop.rt.lockstep import LockstepSimulation
from teleop.schema import build
from teleop.sim_hw.scenarios import SCENARIOS
from teleop.sim_hw.sim_config import SimConfig

ROOT = Path(__file__).resolve().parents[1]


def timed(fn, into: list):
    def call(*args, **kwargs):
        a = time.perf_counter_ns()
        out = fn(*args, **kwargs)
        into.append(time.perf_counter_ns() - a)
        return out

    return call


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cycles", type=int, default=5000, help="cycles of the exploration scenario (default: 5000)")
    args = p.parse_args()
    sim = LockstepSimulation(load_master_config(ROOT / "config/master.toml"),
                             load_slave_config(ROOT / "config/slave.toml"),
                             build(SimConfig, read_toml(ROOT / "config/sim.toml"), "sim.toml"),
                             SCENARIOS["exploration"])
    samples = {}
    for core in (sim.master_core, sim.slave_core):
        core_ns, pipe_ns = [], []
        core.pipeline.step = timed(core.pipeline.step, pipe_ns)  # instance attributes: only these two objects
        core.step = timed(core.step, core_ns)
        samples[core.side] = (core_ns, pipe_ns)
    sim.run(args.cycles)
    for side, (core_ns, pipe_ns) in samples.items():
        core_us, pipe_us = np.array(core_ns[100:]) / 1e3, np.array(pipe_ns[100:]) / 1e3
        added = core_us - pipe_us
        print(f"{side}: core step p50 {np.median(core_us):.1f} us; its pipeline step p50 {np.median(pipe_us):.1f} us; "
              f"the core adds p50 {np.median(added):.1f} us, p90 {np.percentile(added, 90):.1f} us")


if __name__ == "__main__":
    main()
