"""Where the processes of a one-machine run (`teleop demo`, `teleop bench cycle`) go: each node with its own device
simulator on a CPU of their own.

A lab runs each node on its PC, its devices on their own electronics. One machine with fewer CPUs than processes
stands in for that by pairing: the master node and `teleop sim-hw master` on one CPU, the slave node and
`teleop sim-hw slave` on another, each simulator one SCHED_FIFO priority below its node. A simulator then runs only
while its node sleeps: it takes the node's command right after the node's write, steps its plant and answers well
before the node's next read, and neither preempts its node inside a send nor waits behind the other node. Measured
with `teleop demo --duration 20` on 2 CPUs (README, "The real-time demo"): 10-100x fewer missed deadlines than with
the simulators above the nodes wherever the scheduler put them. On one CPU nothing is pinned and each simulator
runs above the nodes, as before.
"""

from __future__ import annotations

import os

SIDES = ("master", "slave")
SHARED_ABOVE_NODES = 5  # a simulator's priority above its node's when the two are not paired on a CPU (80 -> 85)


def paired_cpus(named: dict[str, tuple[int, ...]] | None = None) -> dict[str, tuple[int, ...]] | None:
    """side -> the CPUs of that node and its simulator: those `named` gives the side (a node file's own), else one
    CPU this process may use that the other side is not named: the first for the master, the last for the slave.
    None when this process may use only one CPU, or a side finds none free: the scheduler then places them."""
    named = named or {}
    cpus = sorted(os.sched_getaffinity(0))
    out = {}
    for side in SIDES:
        if named.get(side):
            out[side] = tuple(named[side])
            continue
        other = next(o for o in SIDES if o != side)
        free = [c for c in cpus if c not in named.get(other, ())]
        if len(cpus) < 2 or not free:
            return None
        out[side] = (free[0] if side == "master" else free[-1],)
    return out


def simulator_priority(node_priority: int, paired: bool = True) -> int:
    """The SCHED_FIFO priority of a node's simulator (0: the node runs without SCHED_FIFO, and so does its
    simulator). Paired: one below its node, it runs while its node sleeps. Not paired (one CPU for everything, or
    CPUs the scheduler picks): SHARED_ABOVE_NODES above it, so that a simulator sharing a CPU with the other node
    never answers a period late (README, "The real-time demo", cause 2)."""
    if node_priority <= 0:
        return 0
    if paired:
        return max(node_priority - 1, 1)
    return min(node_priority + SHARED_ABOVE_NODES, 99)


class inherited_affinity:
    """This process's CPU affinity set to `cpus` inside the block (processes started in it inherit it), restored
    after. cpus None: left as it is."""

    def __init__(self, cpus):
        self.cpus = None if cpus is None else set(cpus)

    def __enter__(self):
        self.old = os.sched_getaffinity(0)
        if self.cpus is not None:
            os.sched_setaffinity(0, self.cpus)
        return self

    def __exit__(self, *exc):
        os.sched_setaffinity(0, self.old)
