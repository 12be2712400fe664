"""One simulated CiA 402 drive served on a teleop_ipc bus until SIGTERM: `python drive_server.py CHANNEL NODE`.

The drive answers as soon as a frame arrives (one select on the bus), lets time pass on the monotonic clock,
and prints `ready` once it is on the bus. Used by the test in which the canopen package drives it.
"""

import select
import signal
import sys
import time

import can

from teleop.sim_hw.cia402_drive_sim import Cia402DriveSim

SYNC = 0x080


def main() -> None:
    channel, node = sys.argv[1], int(sys.argv[2])
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    bus = can.Bus(interface="teleop_ipc", channel=channel)
    drive = Cia402DriveSim(node, torque_constant_nm_per_a=0.05)
    position = 0
    print("ready", flush=True)
    try:
        while not stop:
            select.select([bus.fileno()], [], [], 0.002)
            t_ns = time.monotonic_ns()
            msg = bus.recv(timeout=0)
            while msg is not None:
                if msg.arbitration_id == SYNC:
                    position += 1
                    drive.sync(t_ns, position)
                else:
                    drive.receive(msg.arbitration_id, bytes(msg.data), t_ns)
                msg = bus.recv(timeout=0)
            drive.tick(t_ns)
            frames, drive.outbox = drive.outbox, []
            for cid, data in frames:
                bus.send(can.Message(arbitration_id=cid, data=data, is_extended_id=False))
    finally:
        bus.shutdown()


if __name__ == "__main__":
    main()
