"""The wake floor of `teleop bench hal`: what one cycle's bare socket work costs the host loop, with no HAL.

Each cycle, on the same 1 kHz grid, CPU and priority as the HAL's timed cycles, the host receives the echo of
the datagram it sent the cycle before (one non-blocking recv, the answer long there) and sends the next one
(111 bytes, the slave's state datagram's size) to a UDP echo in another process (udp_echo.py). Timed are the
recv and the send only. With `wait="abstime"` the loop sleeps to each deadline as the node does; with "spin" it
busy-waits there (the CPU never idles). The difference between the two is what a process woken from its sleep
pays on this machine for touching the kernel and its own memory again, whatever the work; the HAL's cost net
of it is its gross figure minus this floor (bench_hal.py reports both).
"""

from __future__ import annotations

import select
import socket
import subprocess
import sys

import numpy as np

from teleop.rt.child_process import supervised
from teleop.rt.clocks import MonotonicClock

DATAGRAM_BYTES = 111
ECHO_RT_PRIORITY = 70  # as the device simulators run


class UdpEcho:
    """`python -m teleop.rt.udp_echo` as a child process; close() stops it (idempotent)."""

    def __init__(self, rt_priority: int = ECHO_RT_PRIORITY, timeout_s: float = 10.0):
        self.proc = subprocess.Popen([sys.executable, "-m", "teleop.rt.udp_echo", "--rt-priority", str(rt_priority)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **supervised())
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout_s)
        line = self.proc.stdout.readline() if ready else ""
        if not line.strip().isdigit():
            self.close()
            raise RuntimeError(f"udp_echo did not start within {timeout_s:g} s")
        self.port = int(line)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate()


def wake_floor(cycles: int, period_ns: int, wait: str, warmup: int = 200, echo_cpus=None) -> np.ndarray:
    """recv + send [ns] of each of `cycles` cycles (after `warmup`), against a fresh echo process started on
    `echo_cpus` (None: this process's)."""
    from teleop.rt.placement import inherited_affinity

    with inherited_affinity(echo_cpus):
        echo = UdpEcho()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", 0))
        sock.connect(("127.0.0.1", echo.port))
        sock.setblocking(False)
        clock = MonotonicClock(wait, period_ns if wait == "spin" else 0)
        now, sleep_until = clock.now_ns, clock.sleep_until
        payload = bytes(DATAGRAM_BYTES)
        buf = bytearray(2048)
        times = np.zeros(cycles + warmup, dtype=np.int64)
        deadline = now()
        for k in range(cycles + warmup):
            deadline += period_ns
            sleep_until(deadline)
            a = now()
            try:
                sock.recv_into(buf)
            except BlockingIOError:
                pass  # the echo late (a stalled machine): this cycle's recv found nothing, as the HAL's would
            sock.send(payload)
            times[k] = now() - a
        return times[warmup:]
    finally:
        sock.close()
        echo.close()
