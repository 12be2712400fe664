"""The lockstep simulation on two cores: the master node and its hardware in this process, the slave node and its
hardware in a forked one, meeting once per cycle through shared memory. The record lives in shared memory too:
each side fills its own columns of the one record, and nothing is copied back at the end.

The link's delay is at least one cycle, so in cycle k each side needs only what the other sent in cycle k - d:
both compute cycle k at once, each waiting (spinning) until the other has sent its packet of cycle k - d. A node
sends right after its control step, before its hardware is stepped, so a side may run ahead of the other by up to
d cycles plus a plant step: the jitter of one side stalls the other less often. The shared link
keeps MemoryLink's semantics -- the same seeded loss drawn by the sender, the newest arrived packet -- so a
parallel run gives the same record, bit for bit, as the single-process run of the same seed (tested).
A side that cannot go on (a TeleopError of its simulated hardware: a plant that became non-finite) ends the run as
RunAborted naming the side, the cycle and the reason, exactly as the single-process run does: the slave reports
its failure through the pipe instead of printing a traceback, and the record keeps the cycles before it. A core's
fault is no such end: the slave's state changes come back through the pipe into `events`, in the order of the
single-process run.
No threads; fork start method (Linux).
"""

from __future__ import annotations

import mmap
import multiprocessing as mp
import os
import time

import numpy as np

from teleop.errors import RunAborted, SimulationError, TeleopError
from teleop.link.packets import COMMAND_SIZE, FEEDBACK_SIZE
from teleop.rt.lockstep import LockstepSimulation
from teleop.sim_hw.cycle_record import CycleRecord
from teleop.sim_hw.memory_link import MemoryLink



# how long the master waits for the slave's report once the slave has stopped sending [s]
REPORT_TIMEOUT_S = 5.0


class PeerStopped(SimulationError):
    """The other side stopped sending before the cycle this side waits for."""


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
                raise PeerStopped(f"the other side of the parallel simulation stopped before cycle {j}")
        if self._rows[j, -1] == 0:
            return None
        self.delivered += 1
        return self._rows[j, :-1].tobytes()


def run_parallel(sim: LockstepSimulation, n_cycles: int, progress=None) -> CycleRecord:
    """Run n_cycles of `sim` on two processes; returns the record. `sim` is used up. RunAborted when a side
    refuses to go on; SimulationError when the slave process ends without a word."""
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
    report = None
    try:
        for k in range(n_cycles):
            try:
                sim.master_half(k, rec, k)
            except PeerStopped:
                report = _report(parent_end, REPORT_TIMEOUT_S)
                if report is not None and report[0] == "failed":
                    _, cycle, reason, sim.link_sm.lost, events = report
                    _merge_events(sim, events)
                    raise RunAborted("slave", cycle, cycle * sim.period_s, reason, rec.trim(cycle)) from None
                raise
            except TeleopError as exc:  # the master side refused: once the slave has recorded the cycles
                recorded = _slave_caught_up(sim, slave, k)  # before it, it is stopped (it would wait for k)
                slave.kill()
                raise RunAborted("master", k, k * sim.period_s, str(exc), rec.trim(recorded)) from None
            if progress is not None and k % 100 == 0:
                progress(k, n_cycles)
        report = _report(parent_end, None)  # the slave's columns are in rec already
    except BaseException:  # whatever stopped this side: the slave would wait for it, so it goes too
        slave.kill()
        raise
    finally:
        slave.join(timeout=10)
        if slave.is_alive():
            slave.kill()
            slave.join()
    if report is not None and report[0] == "failed":  # the slave failed after the master's last cycle
        _, cycle, reason, sim.link_sm.lost, events = report
        _merge_events(sim, events)
        raise RunAborted("slave", cycle, cycle * sim.period_s, reason, rec.trim(cycle))
    if slave.exitcode not in (0, None) or report is None:
        raise SimulationError(f"the slave side of the parallel simulation failed (exit code {slave.exitcode})")
    _, sim.link_sm.lost, events = report
    _merge_events(sim, events)
    sim.cycle = n_cycles
    if progress is not None:
        progress(n_cycles, n_cycles)
    return rec


def _merge_events(sim: LockstepSimulation, slave_events: list) -> None:
    """The slave process's state changes among the master's, ordered as the single-process run records them."""
    sim.events = sorted(sim.events + list(slave_events), key=lambda e: (e[0], e[1] != "master"))


def _report(pipe, timeout_s: float | None):
    """The slave's ('ok', packets lost, events) or ('failed', cycle, reason, packets lost, events), or None when
    it ended without one."""
    try:
        if timeout_s is not None and not pipe.poll(timeout_s):
            return None
        return pipe.recv()
    except EOFError:  # the slave ended without reporting: its exit code says why
        return None


def _slave_caught_up(sim: LockstepSimulation, slave, cycle: int, timeout_s: float = 5.0) -> int:
    """After the master's fault in `cycle`: wait (bounded) until the slave has recorded the cycles before it, and
    return how many cycles both sides recorded. The slave has recorded cycle j once it has sent its packet of
    cycle j + 1."""
    sent = sim.link_sm._sent_cycles
    deadline = time.monotonic() + timeout_s
    while sent[0] < cycle + 1 and slave.is_alive() and time.monotonic() < deadline:
        os.sched_yield()
    return max(0, min(cycle, int(sent[0]) - 1))


def _slave_side(sim: LockstepSimulation, n_cycles: int, rec: CycleRecord, pipe) -> None:
    """The slave's cycles; a refusal (TeleopError) is reported as ('failed', cycle, reason, packets lost, events),
    not as a traceback."""
    k = 0
    try:
        for k in range(n_cycles):
            sim.slave_half(k, rec, k)
    except TeleopError as exc:
        pipe.send(("failed", k, str(exc), sim.link_sm.lost, sim.events))
    else:
        pipe.send(("ok", sim.link_sm.lost, sim.events))
    finally:
        pipe.close()
