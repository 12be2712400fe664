"""Each side's half of a lockstep cycle (master_half, slave_half: hardware stand-ins, link, recording and the
core), warm in one process, against the same code of a git revision: A/B of a change to the simulation's own
cost with the machine's load hitting both alike.

As scripts/core_step_ab.py: two lockstep simulations of the scenario, one built from the working tree's `teleop`
package and one from `git archive`'s copy of it at --base (the extensions built in the clone copied in), each
package imported whole under its own name in sys.modules and swapped in while its simulation is built and while
it runs. Rounds alternate between the two; both run the same cycles, recording every one (as `teleop sim` does).
Per round and side the median of the half, of the core step inside it and of their difference (what the
simulation adds around the core); per code the best and the median of the rounds. At the end, whether the two
ran alike: every column of their cycle records, their run records' bytes and a digest of every packet each link
carried. Run from the clone's root:

    .venv/bin/python scripts/lockstep_ab.py --base main [--rounds 9] [--cycles 1000]
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SIDES = ("master", "slave")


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
        self.core_ns = {}
        for core in (self.sim.master_core, self.sim.slave_core):
            self.core_ns[core.side] = []
            core.step = _timed(core.step, self.core_ns[core.side])  # an instance attribute: only this object
        self.rounds = {side: [] for side in SIDES}
        self.packets = hashlib.sha256()  # every packet both links carried, in send order
        for link in (self.sim.link_ms, self.sim.link_sm):
            link.send = _digested(link.send, self.packets)

    def same_run(self, other: Tree) -> bool:
        """Whether this tree's cycles so far were other's: cycle record, run records and packets alike."""
        columns = lambda tree: {f.name: a[:tree.k].tobytes() for f, a in tree.rec.columns()}  # noqa: E731
        return (self.k == other.k and columns(self) == columns(other)
                and np.array_equal(self.sim.run_records.raw[:self.k], other.sim.run_records.raw[:other.k])
                and self.packets.digest() == other.packets.digest())

    def run(self, cycles: int, keep: bool = True) -> None:
        sys.modules.update(self.modules)  # any import at run time finds this tree's modules
        sim, rec = self.sim, self.rec
        clock = time.perf_counter_ns
        half_ns = np.zeros((cycles, 2), dtype=np.int64)
        for i, k in enumerate(range(self.k, self.k + cycles)):
            a = clock()
            sim.master_half(k, rec, k)
            b = clock()
            sim.slave_half(k, rec, k)
            c = clock()
            sim.cycle = k + 1
            half_ns[i] = b - a, c - b
        self.k += cycles
        for j, side in enumerate(SIDES):
            half_us, core_us = half_ns[:, j] / 1e3, np.array(self.core_ns[side]) / 1e3
            if keep:
                self.rounds[side].append((np.median(half_us), np.median(core_us), np.median(half_us - core_us)))
            self.core_ns[side].clear()


def _digested(send, digest):
    def call(cycle, packet):
        digest.update(packet)
        send(cycle, packet)

    return call


def _timed(fn, into: list):
    clock = time.perf_counter_ns

    def call(*args, **kwargs):
        a = clock()
        out = fn(*args, **kwargs)
        into.append(clock() - a)
        return out

    return call


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD", help="the git revision to compare with (default HEAD)")
    ap.add_argument("--rounds", type=int, default=9, help="alternating rounds per code (default 9)")
    ap.add_argument("--cycles", type=int, default=1000, help="cycles per round (default 1000)")
    ap.add_argument("--warmup", type=int, default=300, help="cycles run untimed first (default 300)")
    ap.add_argument("--scenario", default="exploration", help="the lockstep scenario (default exploration)")
    args = ap.parse_args()
    total = args.warmup + args.rounds * args.cycles
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.base, "teleop"], check=True,
                             capture_output=True).stdout
    with tempfile.TemporaryDirectory() as folder:
        with tarfile.open(fileobj=BytesIO(archive)) as tar:
            tar.extractall(folder, filter="data")
        for built in ROOT.glob("teleop/**/*.so"):  # extensions built in the clone, not in git: the same in both
            shutil.copy2(built, Path(folder) / built.relative_to(ROOT))
        trees = [Tree(f"base ({args.base})", Path(folder), args.scenario, total),
                 Tree("working tree", ROOT, args.scenario, total)]
        for tree in trees:
            tree.run(args.warmup, keep=False)
        for r in range(args.rounds):
            for tree in (trees if r % 2 == 0 else trees[::-1]):
                tree.run(args.cycles)
    for side in SIDES:
        for tree in trees:
            rounds = np.array(tree.rounds[side])
            best, median = rounds.min(axis=0), np.median(rounds, axis=0)
            print(f"{side}_half, {tree.label}: p50 best {best[0]:.1f} / median {median[0]:.1f} us; core step "
                  f"{best[1]:.1f} / {median[1]:.1f} us; outside the core {best[2]:.1f} / {median[2]:.1f} us")
    same = trees[0].same_run(trees[1])
    print(f"records and packets of the {trees[0].k} cycles: {'identical' if same else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
