"""Each side's half of a lockstep cycle (master_half, slave_half: hardware stand-ins, link, recording and the
core), warm in one process, against the same code of a git revision: A/B of a change to the simulation's own
cost with the machine's load hitting both alike.

The two simulations are scripts/core_step_ab.py's (its Tree: the working tree's `teleop` package and `git
archive`'s copy of it at --base, each imported whole under its own name and swapped in while it runs; their core
and pipeline steps timed alike), run in alternating rounds over the same cycles, recording every one (as `teleop
sim` does). Per round and side the median of the half, of the core step inside it and of their difference (what
the simulation adds around the core); per code the best and the median of the rounds. At the end, whether the two
ran alike: every column of their cycle records, their run records' bytes and a digest of every packet each link
carried. Run from the clone's root:

    .venv/bin/python scripts/lockstep_ab.py --base main [--rounds 9] [--cycles 1000]
"""

from __future__ import annotations

import hashlib
import sys
import time

import numpy as np

from core_step_ab import Tree as CoreTree, compare

SIDES = ("master", "slave")


class Tree(CoreTree):
    """core_step_ab's tree, with each half timed and every packet digested."""

    def __init__(self, label, root, scenario: str, cycles: int):
        super().__init__(label, root, scenario, cycles)
        self.rounds = {side: [] for side in SIDES}
        self.packets = hashlib.sha256()  # every packet both links carried, in send order
        for link in (self.sim.link_ms, self.sim.link_sm):
            link.send = _digested(link.send, self.packets)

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
            core_ns, pipe_ns = self.ns[side]
            half_us, core_us = half_ns[:, j] / 1e3, np.array(core_ns) / 1e3
            if keep:
                self.rounds[side].append((np.median(half_us), np.median(core_us), np.median(half_us - core_us)))
            core_ns.clear()
            pipe_ns.clear()

    def same_run(self, other: Tree) -> bool:
        """Whether this tree's cycles so far were other's: cycle record, run records and packets alike."""
        columns = lambda tree: {f.name: a[:tree.k].tobytes() for f, a in tree.rec.columns()}  # noqa: E731
        return (self.k == other.k and columns(self) == columns(other)
                and np.array_equal(self.sim.run_records.raw[:self.k], other.sim.run_records.raw[:other.k])
                and self.packets.digest() == other.packets.digest())


def _digested(send, digest):
    def call(cycle, packet):
        digest.update(packet)
        send(cycle, packet)

    return call


def main() -> None:
    trees = compare(Tree, __doc__.splitlines()[0])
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
