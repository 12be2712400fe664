"""The slave's robot hardware read + write on the I/O board, the board simulator in this process over loopback
UDP (the HIL suite's LockstepBoardRig), timed in four ways with the same code and data: cycles back to back,
after a 0.8 ms sleep (clock_nanosleep), after a 0.8 ms busy-wait (the CPU kept), and after a sleep with
/dev/cpu_dma_latency held at 0. Beside each, the share of the run the CPU spent idle and in other tasks (from
/proc/stat), so a slow slept cycle can be told apart as "the CPU idled" (a halted virtual CPU waking) or "other
work ran on it" (its caches taken). Run from the clone's root as root (SCHED_FIFO):

    .venv/bin/python scripts/hal_wake_cost.py [--cycles N]
"""

import argparse
import os
import struct
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from hil_rigs import P, LockstepBoardRig  # noqa: E402

PAUSE_NS = 800_000


def cpu_times(cpu: int) -> tuple[int, int]:
    """(idle, busy) jiffies of one CPU from /proc/stat."""
    with open("/proc/stat") as f:
        for line in f:
            if line.startswith(f"cpu{cpu} "):
                v = [int(x) for x in line.split()[1:]]
                idle = v[3] + v[4]
                return idle, sum(v[:8]) - idle
    return 0, 0


def pause(how: str) -> None:
    if how == "sleep":
        time.sleep(PAUSE_NS * 1e-9)
    elif how == "busy":
        end = time.monotonic_ns() + PAUSE_NS
        while time.monotonic_ns() < end:
            pass


def timed(rig, hw, k0: int, n: int, how: str, cpu: int) -> dict:
    """p50, p99 [us] of read + write over n cycles from cycle k0 (the first 100 left out), and the CPU's idle
    share over them."""
    samples = []
    idle0, busy0 = cpu_times(cpu)
    for k in range(k0, k0 + n):
        t = rig.clock(k)
        rig.begin_cycle(t)
        pause(how)
        a = time.perf_counter_ns()
        hw.read(t, P)
        hw.write(t, P, np.zeros(hw.n))
        samples.append(time.perf_counter_ns() - a)
        rig.end_cycle(t)
    idle1, busy1 = cpu_times(cpu)
    us = np.array(samples[100:]) / 1e3
    total = max(1, (idle1 - idle0) + (busy1 - busy0))
    return {"p50": round(float(np.percentile(us, 50)), 1), "p99": round(float(np.percentile(us, 99)), 1),
            "cpu_idle_share": round((idle1 - idle0) / total, 2)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=1500, help="cycles per mode and round (default 1500)")
    args = ap.parse_args()
    cpu = max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(80))
    except PermissionError:
        print("warning: no SCHED_FIFO (run as root for the figures in README)")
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
            for how in ("none", "sleep", "busy", "sleep+dma"):
                latency = None
                if how == "sleep+dma":
                    latency = open("/dev/cpu_dma_latency", "wb", buffering=0)
                    latency.write(struct.pack("i", 0))
                r = timed(rig, hw, k, args.cycles, how.split("+")[0], cpu)
                if latency is not None:
                    latency.close()
                label = {"none": "back to back", "sleep": "after a 0.8 ms sleep", "busy": "after a 0.8 ms busy-wait",
                         "sleep+dma": "after a sleep, dma latency 0"}[how]
                print(f"{label:30s} p50 {r['p50']:6.1f} us  p99 {r['p99']:6.1f} us   CPU {cpu} idle "
                      f"{100 * r['cpu_idle_share']:.0f} % of the run")
                k += args.cycles
    finally:
        rig.close()


if __name__ == "__main__":
    main()
