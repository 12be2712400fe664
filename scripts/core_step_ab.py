"""Each side's core step and the pipeline step inside it, warm in one process, against the same code of a git
revision: A/B of a change to the cores or the pipelines with the machine's load hitting both alike.

Two lockstep simulations of the exploration scenario, one built from the working tree's `teleop` package and one
from `git archive`'s copy of it at --base (the extensions built in the clone copied in), each package imported
whole under its own name in sys.modules, swapped in while its simulation is built and while it runs, so that no
module of one calls into the other's. Rounds
alternate between the two; both simulations run the same cycles of the scenario. Per round and side the median
of the core step, of its pipeline step and of their difference (what the core adds); per code the best and the
median of the rounds. Run from the clone's root:

    .venv/bin/python scripts/core_step_ab.py --base main [--rounds 9] [--cycles 1000]
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from contextlib import contextmanager
from io import BytesIO
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _teleop_modules() -> dict:
    return {k: m for k, m in sys.modules.items() if k == "teleop" or k.startswith("teleop.")}


class Tree:
    """One copy of the `teleop` package, its simulation and its timings."""

    def __init__(self, label: str, root: Path, scenario: str, cycles: int):
        self.label = label
        for k in _teleop_modules():
            del sys.modules[k]
        sys.path.insert(0, str(root))
        try:
            config = importlib.import_module("teleop.rt.config")
            lockstep = importlib.import_module("teleop.rt.lockstep")
            schema = importlib.import_module("teleop.schema")
            scenarios = importlib.import_module("teleop.sim_hw.scenarios")
            sim_config = importlib.import_module("teleop.sim_hw.sim_config")
            assert Path(lockstep.__file__).is_relative_to(root), lockstep.__file__
            self.sim = lockstep.LockstepSimulation(
                config.load_master_config(ROOT / "config/master.toml"),
                config.load_slave_config(ROOT / "config/slave.toml"),
                schema.build(sim_config.SimConfig, config.read_toml(ROOT / "config/sim.toml"), "sim.toml"),
                scenarios.SCENARIOS[scenario])
        finally:
            sys.path.remove(str(root))
        self.modules = _teleop_modules()
        self.rec = self.sim.new_record(cycles)
        self.k = 0
        self.ns = {}
        for core in (self.sim.master_core, self.sim.slave_core):
            core_ns, pipe_ns = [], []
            core.pipeline.step = _timed(core.pipeline.step, pipe_ns)  # instance attributes: only these objects
            core.step = _timed(core.step, core_ns)
            self.ns[core.side] = (core_ns, pipe_ns)
        self.rounds = {side: [] for side in self.ns}

    def run(self, cycles: int, keep: bool = True) -> None:
        sys.modules.update(self.modules)  # any import at run time finds this tree's modules
        sim, rec = self.sim, self.rec
        for k in range(self.k, self.k + cycles):
            sim.master_half(k, rec, k)
            sim.slave_half(k, rec, k)
            sim.cycle = k + 1
        self.k += cycles
        for side, (core_ns, pipe_ns) in self.ns.items():
            core_us, pipe_us = np.array(core_ns) / 1e3, np.array(pipe_ns) / 1e3
            if keep:
                self.rounds[side].append((np.median(core_us), np.median(pipe_us), np.median(core_us - pipe_us)))
            core_ns.clear()
            pipe_ns.clear()


def _timed(fn, into: list):
    clock = time.perf_counter_ns

    def call(*args, **kwargs):
        a = clock()
        out = fn(*args, **kwargs)
        into.append(clock() - a)
        return out

    return call


@contextmanager
def base_package(base: str):
    """A temporary folder holding `git archive`'s `teleop` package at revision `base`, with the extensions built
    in the clone (not in git: the same in both) copied in; yields its path."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", base, "teleop"], check=True,
                             capture_output=True).stdout
    with tempfile.TemporaryDirectory() as folder:
        with tarfile.open(fileobj=BytesIO(archive)) as tar:
            tar.extractall(folder, filter="data")
        for built in ROOT.glob("teleop/**/*.so"):
            shutil.copy2(built, Path(folder) / built.relative_to(ROOT))
        yield Path(folder)


def alternate(trees: list, warmup: int, rounds: int, cycles: int) -> None:
    """Each tree's warm-up untimed, then `rounds` rounds of `cycles`, the trees' order swapped every round."""
    for tree in trees:
        tree.run(warmup, keep=False)
    for r in range(rounds):
        for tree in (trees if r % 2 == 0 else trees[::-1]):
            tree.run(cycles)


def compare(tree_class, description: str) -> list:
    """The command line's A/B: a tree_class(label, root, scenario, cycles) of --base and one of the working tree,
    run in alternating rounds (see alternate); returns [base, working tree]."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--base", default="HEAD", help="the git revision to compare with (default HEAD)")
    ap.add_argument("--rounds", type=int, default=9, help="alternating rounds per code (default 9)")
    ap.add_argument("--cycles", type=int, default=1000, help="cycles per round (default 1000)")
    ap.add_argument("--warmup", type=int, default=300, help="cycles run untimed first (default 300)")
    ap.add_argument("--scenario", default="exploration", help="the lockstep scenario (default exploration)")
    args = ap.parse_args()
    total = args.warmup + args.rounds * args.cycles
    with base_package(args.base) as folder:
        trees = [tree_class(f"base ({args.base})", folder, args.scenario, total),
                 tree_class("working tree", ROOT, args.scenario, total)]
        alternate(trees, args.warmup, args.rounds, args.cycles)
    return trees


def main() -> None:
    trees = compare(Tree, __doc__.splitlines()[0])
    for side in ("master", "slave"):
        for tree in trees:
            rounds = np.array(tree.rounds[side])
            best, median = rounds.min(axis=0), np.median(rounds, axis=0)
            print(f"{side}, {tree.label}: core step p50 best {best[0]:.1f} / median {median[0]:.1f} us; pipeline "
                  f"{best[1]:.1f} / {median[1]:.1f} us; the core adds {best[2]:.1f} / {median[2]:.1f} us")


if __name__ == "__main__":
    main()
