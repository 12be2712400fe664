"""A UDP echo in its own process, the far end of `teleop bench hal`'s wake floor (bench_wake.py).

    python -m teleop.rt.udp_echo [--rt-priority P]

Binds 127.0.0.1 on a free port, prints the port on one line, then sends every datagram back to its sender at
once, blocking in recvfrom between them, until SIGTERM: the least a device simulator in another process can do.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import sys

from teleop.rt.child_process import stop_with_supervisor


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m teleop.rt.udp_echo")
    p.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority, 0 for none (default 0)")
    args = p.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    stop_with_supervisor()  # the benchmark that started it may die: stop with it
    if args.rt_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
        except PermissionError:
            pass  # the host's report says whether it ran real-time; the echo then runs as it can
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        print(sock.getsockname()[1], flush=True)
        buf = bytearray(2048)
        while True:
            n, addr = sock.recvfrom_into(buf)
            sock.sendto(memoryview(buf)[:n], addr)


if __name__ == "__main__":
    sys.exit(main())
