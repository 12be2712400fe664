"""The slave's robot hardware read + write on the I/O board, the board simulator in this process over loopback
UDP (the HIL suite's LockstepBoardRig), timed with cycles back to back and with a 0.8 ms sleep before each:
what a cycle costs a process woken from its sleep on this machine. Run from the clone's root as root (SCHED_FIFO):

    .venv/bin/python scripts/hal_wake_cost.py [--hold-dma-latency]
"""

import os
import struct
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from hil_rigs import P, LockstepBoardRig  # noqa: E402


def timed(rig, hw, k0: int, n: int, sleep_s: float) -> tuple[float, float]:
    """p50, p99 [us] of read + write over n cycles from cycle k0 (the first 100 left out)."""
    samples = []
    for k in range(k0, k0 + n):
        t = rig.clock(k)
        rig.begin_cycle(t)
        if sleep_s:
            time.sleep(sleep_s)
        a = time.perf_counter_ns()
        hw.read(t, P)
        hw.write(t, P, np.zeros(hw.n))
        samples.append(time.perf_counter_ns() - a)
        rig.end_cycle(t)
    us = np.array(samples[100:]) / 1e3
    return round(float(np.percentile(us, 50)), 1), round(float(np.percentile(us, 99)), 1)


def main() -> None:
    os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(80))
    except PermissionError:
        print("warning: no SCHED_FIFO (run as root for the figures in README)")
    latency = None
    if "--hold-dma-latency" in sys.argv:
        latency = open("/dev/cpu_dma_latency", "wb", buffering=0)
        latency.write(struct.pack("i", 0))
    rig = LockstepBoardRig("slave")
    hw = rig.hardware
    try:
        hw.configure()
        for k in range(50):
            t = rig.clock(k)
            rig.begin_cycle(t)
            hw.read(t, P)
            hw.write(t, P, np.zeros(hw.n))
            rig.end_cycle(t)
        hw.activate()
        k = 100
        for _ in range(2):
            print("back to back  p50 / p99 [us]:", *timed(rig, hw, k, 1500, 0.0))
            print("after a sleep p50 / p99 [us]:", *timed(rig, hw, k + 1500, 1500, 0.0008))
            k += 3000
    finally:
        rig.close()
        if latency is not None:
            latency.close()


if __name__ == "__main__":
    main()
