"""The lockstep simulation on two cores: the master node and its hardware in this process, the slave node and its
hardware in a forked one, meeting once per cycle through shared memory. The record lives in shared memory too:
each side fills its own columns of the one record, and nothing is copied back at the end.

The link's delay is at least one cycle, so in cycle k each side needs only what the other sent in cycle k - d:
both compute cycle k at once, each waiting (spinning) until the other has sent its packet of cycle k - d. A node
sends right after its control step, before its hardware is stepped, so a side may run ahead of the other by up to
d cycles plus a plant step: the jitter of one side stalls the other less often. The shared link
keeps MemoryLink's semantics -- the same seeded loss drawn by the sender, the newest arrived packet -- so a
parallel run gives the same record, bit for bit, as the single-process run of the same seed (tested).
No threads; fork start method (Linux).
"""

from __future__ import annotations

import mmap
import multiprocessing as mp
import os

import numpy as np

from teleop.errors import SimulationError
from teleop.link.packets import COMMAND_SIZE, FEEDBACK_SIZE
from teleop.sim_hw.cycle_record import CycleRecord
from teleop.sim_hw.lockstep import LockstepSimulation
from teleop.sim_hw.memory_link import MemoryLink



def _shared(shape: tuple[int, ...], dtype) -> np.ndarray:
    """A numpy view of memory that a forked child shares with its parent: an anonymous shared mapping (not a
    file in /dev/shm, whose size containers often limit), zero-filled, freed with the last view."""
    dtype = np.dtype(dtype)
    count = int(np.prod(shape, dtype=np.int64))
    memory = mmap.mmap(-1, max(count * dtype.itemsize, 1))  # MAP_SHARED | MAP_ANONYMOUS
    return np.frombuffer(memory, dtype=dtype, count=count).reshape(shape)


class SharedLink:
    """MemoryLink's send/receive over a shared buffer of one row per cycle: the packet's bytes (the link's
    packets, as on the wire) and a sent flag."""

    def __init__(self, link: MemoryLink, n_cycles: int, packet_size: int):
        self.delay_cycles = link.delay_cycles
        self.loss_probability = link.loss_probability
        self._rng = link._rng
        self._size = packet_size
        self._rows = _shared((n_cycles, packet_size + 1), np.uint8)
        self._sent_cycles = _shared((1,), np.int64)  # cycles whose send is complete (delivered or lost)
        self.peer_alive = lambda: True  # set by the runner: a dead peer must end the wait, not hang it
        self.sent = self.lost = self.delivered = 0

    def send(self, cycle: int, packet) -> None:
        self.sent += 1
        if self.loss_probability and self._rng.random() < self.loss_probability:  # the draw MemoryLink makes
            self.lost += 1
            self._rows[cycle, -1] = 0
        else:
            self._rows[cycle, :-1] = np.frombuffer(packet, dtype=np.uint8, count=self._size)
            self._rows[cycle, -1] = 1
        self._sent_cycles[0] = cycle + 1  # after the row: the reader checks this first (x86 keeps store order)

    def receive(self, cycle: int):
        j = cycle - self.delay_cycles
        if j < 0:
            return None
        sent = self._sent_cycles
        spins = 0
        while sent[0] <= j:  # the other side has not sent its packet of cycle j yet
            os.sched_yield()
            spins += 1
            if spins % 20000 == 0 and not self.peer_alive():
                raise SimulationError(f"the other side of the parallel simulation stopped before cycle {j}")
        if self._rows[j, -1] == 0:
            return None
        self.delivered += 1
        return self._rows[j, :-1].tobytes()


def run_parallel(sim: LockstepSimulation, n_cycles: int, progress=None) -> CycleRecord:
    """Run n_cycles of `sim` on two processes; returns the record. `sim` is used up."""
    sim.link_ms = SharedLink(sim.link_ms, n_cycles, COMMAND_SIZE)
    sim.link_sm = SharedLink(sim.link_sm, n_cycles, FEEDBACK_SIZE)
    rec = sim.new_record(n_cycles, allocate=_shared)  # one record in shared memory, made before the fork
    ctx = mp.get_context("fork")
    parent_end, child_end = ctx.Pipe(duplex=False)
    slave = ctx.Process(target=_slave_side, args=(sim, n_cycles, rec, child_end), daemon=True)
    parent_pid = os.getpid()
    sim.link_ms.peer_alive = lambda: os.getppid() == parent_pid  # read by the slave (the child)
    slave.start()
    sim.link_sm.peer_alive = slave.is_alive  # read by the master (this process)
    child_end.close()
    try:
        for k in range(n_cycles):
            sim.master_half(k, rec, k)
            if progress is not None and k % 100 == 0:
                progress(k, n_cycles)
        lost = parent_end.recv()  # the slave's columns are in rec already
    except EOFError:  # the slave ended without reporting: its exit code says why
        lost = None
    finally:
        slave.join(timeout=10)
        if slave.is_alive():
            slave.kill()
    if slave.exitcode not in (0, None) or lost is None:
        raise SimulationError(f"the slave side of the parallel simulation failed (exit code {slave.exitcode})")
    sim.link_sm.lost = lost
    sim.cycle = n_cycles
    if progress is not None:
        progress(n_cycles, n_cycles)
    return rec


def _slave_side(sim: LockstepSimulation, n_cycles: int, rec: CycleRecord, pipe) -> None:
    for k in range(n_cycles):
        sim.slave_half(k, rec, k)
    pipe.send(sim.link_sm.lost)
    pipe.close()
