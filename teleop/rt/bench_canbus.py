"""Benchmark of a python-can interface between two processes: the bus traffic of one CAN side, no devices.

Per bus and cycle the host sends 7 RPDOs and a SYNC (8 frames) and an echo process answers each SYNC with 9
frames (7 TPDOs, JR3 FORCES and MOMENTS), as a drive bus of the slave does. Two figures per interface:

- `round_trip_us`: from the host's first send to the last of the answers of every bus received (recv with a
  timeout): the latency a 1 kHz cycle needs well below 1 ms, so that the answers to SYNC k are there for the
  read of cycle k+1;
- `read_write_us`: what the HAL pays inside its cycle, paced at 1 kHz: drain every bus without blocking (the
  answers to the previous SYNC, already arrived), then send the 8 frames per bus, through the HAL's own path
  (drivers/can_frames.py: recv_raw and one send_raw_burst per bus where the bus has them, else python-can's
  recv/send frame by frame); the echo answers through the same path, as CanDeviceSet does. `frames_lost` counts answers
  missing at the next read.

The echo process waits in one select over every bus's fileno(), as a device simulator can. Run:
    teleop bench canbus --interface teleop_ipc --buses 3 [--rt-priority 80] [--json]
    (or python -m teleop.rt.bench_canbus with the same options)
Channels: teleop_ipc uses unique names; udp_multicast one group and port per bus (239.74.163.x, the traffic of
this machine's loopback only when, as in CI, no other interface is up).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import select
import sys
import time

from pathlib import Path

import numpy as np

RPDOS_PER_BUS = 7
ANSWERS_PER_SYNC = 9
SYNC_ID = 0x080


def channels_for(interface: str, buses: int) -> list[dict]:
    """can.Bus keyword arguments of `buses` buses of the interface, unique to this run."""
    tag = f"{os.getpid()}"
    if interface == "udp_multicast":
        return [{"interface": interface, "channel": f"239.74.163.{1 + i}", "port": 43300 + i} for i in range(buses)]
    if interface == "socketcan":
        return [{"interface": interface, "channel": f"vcan{i}"} for i in range(buses)]
    return [{"interface": interface, "channel": f"bench-{tag}-{i}"} for i in range(buses)]


def _per_frame(bus):
    """burst_sender's fallback: the frames one send at a time (to measure what bursts save)."""
    from teleop.drivers.can_frames import frame_sender

    send_frame = frame_sender(bus)

    def send_burst(frames):
        for cid, data in frames:
            send_frame(cid, data)
    return send_burst


def _echo(bus_kwargs: list[dict], ready, stop, rt_priority: int | None = None, bursts: bool = True) -> None:
    import can

    if rt_priority is not None:
        from teleop.rt.realtime import apply_realtime

        apply_realtime(priority=rt_priority, lock_memory=False)

    from teleop.drivers.can_frames import burst_sender, frame_reader

    buses = [can.Bus(**kw) for kw in bus_kwargs]
    readers = [frame_reader(bus) for bus in buses]
    senders = [burst_sender(bus) if bursts else _per_frame(bus) for bus in buses]
    answers = [(0x181 + k, bytes(6 if k < RPDOS_PER_BUS else 8)) for k in range(ANSWERS_PER_SYNC)]
    ready.set()
    try:
        fds = [bus.fileno() for bus in buses]
        while not stop.is_set():
            select.select(fds, [], [], 0.01)  # readable when any bus has a frame
            for next_frame, send_burst in zip(readers, senders):  # as CanDeviceSet answers
                frame = next_frame()
                while frame is not None:
                    if frame[0] == SYNC_ID:
                        send_burst(answers)
                    frame = next_frame()
    finally:
        for bus in buses:
            bus.shutdown()


def run(interface: str = "teleop_ipc", buses: int = 3, cycles: int = 2000, rt_priority: int | None = None,
        bursts: bool = True) -> dict:
    """Both figures (module docstring) for `buses` buses of `interface`; times in microseconds.

    rt_priority: SCHED_FIFO priority of the host (the echo 10 below it), or None for normal scheduling; a
    missing privilege is reported in `realtime_warnings`."""
    import can

    from teleop.rt.realtime import apply_realtime, restore_normal_scheduling

    kwargs = channels_for(interface, buses)
    ctx = multiprocessing.get_context("spawn")
    ready, stop = ctx.Event(), ctx.Event()
    host = [can.Bus(**kw) for kw in kwargs]  # the host joins first: the echo's connections reach it
    echo_priority = None if rt_priority is None else max(1, rt_priority - 10)
    echo = ctx.Process(target=_echo, args=(kwargs, ready, stop, echo_priority, bursts), daemon=True)
    echo.start()
    rt = apply_realtime(priority=rt_priority, lock_memory=False) if rt_priority is not None else None
    try:
        if not ready.wait(30):
            raise RuntimeError("the echo process did not start")
        frames = [can.Message(arbitration_id=0x201 + k, data=bytes(4), is_extended_id=False) for k in range(RPDOS_PER_BUS)]
        frames.append(can.Message(arbitration_id=SYNC_ID, data=b"", is_extended_id=False))
        own = interface == "udp_multicast"  # it hands the sender its own frames back: skip them as the HAL must
        sent_ids = {f.arbitration_id for f in frames}

        def answer(msg) -> bool:
            return not (own and msg.arbitration_id in sent_ids)

        time.sleep(0.2)
        round_trip = np.empty(cycles)
        for c in range(cycles):
            t0 = time.perf_counter_ns()
            for bus in host:
                for f in frames:
                    bus.send(f)
            for bus in host:
                got = 0
                while got < ANSWERS_PER_SYNC:
                    msg = bus.recv(timeout=0.05)
                    if msg is None:
                        break
                    got += answer(msg)
            round_trip[c] = (time.perf_counter_ns() - t0) / 1e3
        time.sleep(0.01)
        for bus in host:
            while bus.recv(timeout=0) is not None:
                pass

        from teleop.drivers.can_frames import burst_sender, frame_reader

        readers = [frame_reader(bus) for bus in host]
        senders = [burst_sender(bus) if bursts else _per_frame(bus) for bus in host]
        raw_frames = [(f.arbitration_id, bytes(f.data)) for f in frames]
        read_write = np.empty(cycles)
        read_write_cpu = np.empty(cycles)
        lost = 0
        period_ns = 1_000_000
        deadline = time.monotonic_ns() + period_ns
        for c in range(cycles + 1):
            while time.monotonic_ns() < deadline:
                time.sleep(max(0.0, (deadline - time.monotonic_ns()) / 1e9 - 5e-5))
            deadline += period_ns
            t0 = time.perf_counter_ns()
            c0 = time.thread_time_ns()
            for next_frame in readers:
                got = 0
                frame = next_frame()
                while frame is not None:
                    got += not (own and frame[0] in sent_ids)
                    frame = next_frame()
                if c > 0:
                    lost += max(0, ANSWERS_PER_SYNC - got)
            for send_burst in senders:
                send_burst(raw_frames)
            if c > 0:
                read_write[c - 1] = (time.perf_counter_ns() - t0) / 1e3
                read_write_cpu[c - 1] = (time.thread_time_ns() - c0) / 1e3
    finally:
        stop.set()
        echo.join(10)
        if echo.is_alive():
            echo.kill()
            echo.join()
        for bus in host:
            bus.shutdown()
        if rt is not None:
            restore_normal_scheduling(rt)
    return {
        "interface": interface, "buses": buses, "cycles": cycles, "bursts": bursts,
        "frames_per_cycle": buses * (len(frames) + ANSWERS_PER_SYNC),
        "round_trip_us_p50": float(np.percentile(round_trip, 50)),
        "round_trip_us_p99": float(np.percentile(round_trip, 99)),
        "read_write_us_p50": float(np.percentile(read_write, 50)),
        "read_write_us_p99": float(np.percentile(read_write, 99)),
        "read_write_cpu_us_p50": float(np.percentile(read_write_cpu, 50)),
        "answers_late": int(lost),
        "rt_priority": rt.fifo_priority if rt is not None else None,
        "realtime_warnings": rt.warnings if rt is not None else [],
        **per_frame_costs(interface),
    }


def per_frame_costs(interface: str, frames: int = 150, repeats: int = 20) -> dict:
    """Median cost [us] of one send, one recv of a pending frame and one recv of an empty bus, between two
    buses of one process (no scheduling in the figure)."""
    import can

    kw = channels_for(interface, 1)[0]
    if interface not in ("udp_multicast", "socketcan"):
        kw["channel"] += "-pair"
    a, b = can.Bus(**kw), can.Bus(**kw)
    try:
        m = can.Message(arbitration_id=0x201, data=bytes(4), is_extended_id=False)
        a.send(m)
        b.recv(0.1)
        while a.recv(0) is not None:
            pass
        costs = np.empty((repeats, 3))
        for r in range(repeats):
            t0 = time.perf_counter_ns()
            for _ in range(frames):
                a.send(m)
            t1 = time.perf_counter_ns()
            for _ in range(frames):
                b.recv(0)
            t2 = time.perf_counter_ns()
            for _ in range(frames):
                b.recv(0)
            t3 = time.perf_counter_ns()
            costs[r] = (t1 - t0, t2 - t1, t3 - t2)
            while a.recv(0) is not None:  # udp_multicast: the sender's own copies
                pass
        med = np.median(costs, axis=0) / frames / 1e3
        raw = {}
        if hasattr(a, "recv_raw"):
            for r in range(repeats):
                t0 = time.perf_counter_ns()
                for _ in range(frames):
                    a.send_raw(0x201, b"\0\0\0\0")
                t1 = time.perf_counter_ns()
                for _ in range(frames):
                    b.recv_raw()
                t2 = time.perf_counter_ns()
                costs[r, :2] = (t1 - t0, t2 - t1)
            med_raw = np.median(costs[:, :2], axis=0) / frames / 1e3
            raw = {"send_raw_us": float(med_raw[0]), "recv_raw_us": float(med_raw[1])}
    finally:
        a.shutdown()
        b.shutdown()
    return {"send_us": float(med[0]), "recv_us": float(med[1]), "recv_empty_us": float(med[2]), **raw}


def transport_cycle(side: str = "slave", interface: str = "teleop_ipc", cycles: int = 3000,
                    rt_priority: int | None = None) -> dict:
    """CanTransport read() and write() [us] of one side's example config against its CanDeviceSet, both in
    this process on `interface` (lockstep: the devices step between the host's cycles, outside the timing)."""
    import dataclasses
    import tempfile

    from teleop.drivers.can_transport import CanTransport
    from teleop.drivers.hardware_config import load_hardware_config
    from teleop.sim_hw.can_device_set import CanDeviceSet

    root = Path(__file__).resolve().parents[2] / "config" / "hardware"
    cfg = load_hardware_config(root / f"{side}_can.toml")
    cfg = dataclasses.replace(cfg, buses=tuple(dataclasses.replace(b, interface=interface,
                                                                   channel=f"tc{os.getpid()}-{b.name}")
                                               for b in cfg.buses))

    class Robot:  # SimulatedRobotIO: still joints, a constant JR3 reading
        counts = np.zeros(cfg.n_joints, dtype=np.int64)

        def encoder_counts(self):
            return self.counts

        def apply(self, current_a, enabled):
            pass

        def jr3_sample(self):
            return np.array([1, 2, 3, 4, 5, 6], dtype=np.int16), 0, 0

    with tempfile.TemporaryDirectory() as tmp:
        os.environ.setdefault("TELEOP_CAN_IPC_DIR", tmp)
        devices = CanDeviceSet(cfg, Robot())
        t = [0]

        def idle():
            t[0] += 10_000
            devices.step(t[0])

        host = CanTransport(cfg, idle=idle)
        from teleop.rt.realtime import apply_realtime, restore_normal_scheduling

        rt = apply_realtime(priority=rt_priority, lock_memory=False) if rt_priority is not None else None
        try:
            host.configure()
            host.activate()
            current = np.full(cfg.n_joints, 0.3)
            read_us, write_us = np.empty(cycles), np.empty(cycles)
            for k in range(cycles):
                t[0] += 1_000_000
                a = time.perf_counter_ns()
                host.read(t[0], 1_000_000)
                b = time.perf_counter_ns()
                host.write(t[0], 1_000_000, True, current)
                c = time.perf_counter_ns()
                devices.step(t[0])
                read_us[k], write_us[k] = (b - a) / 1e3, (c - b) / 1e3
        finally:
            if rt is not None:
                restore_normal_scheduling(rt)
            host.close()
            devices.close()
    return {"side": side, "interface": interface, "cycles": cycles,
            "read_us_p50": float(np.median(read_us)), "write_us_p50": float(np.median(write_us)),
            "read_write_us_p99": float(np.percentile(read_us + write_us, 99)),
            "rt_priority": rt.fifo_priority if rt is not None else None}


def _cycles(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--cycles = {text!r}: expected an integer >= 100") from None
    if n < 100:
        raise argparse.ArgumentTypeError(f"--cycles = {n}: allowed >= 100 (percentiles need the samples)")
    return n


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `teleop bench canbus` and `python -m teleop.rt.bench_canbus`."""
    p.add_argument("--interface", default="teleop_ipc",
                   help="python-can interface: teleop_ipc, udp_multicast, socketcan (vcan0..) (default teleop_ipc)")
    p.add_argument("--buses", type=int, default=3, choices=range(1, 6), metavar="1-5", help="buses (default 3)")
    p.add_argument("--cycles", type=_cycles, default=2000, help="cycles per figure, >= 100 (default 2000)")
    p.add_argument("--rt-priority", type=int, default=None, choices=range(11, 100), metavar="11-99",
                   help="SCHED_FIFO priority of the host, the echo 10 below (default: normal scheduling)")
    p.add_argument("--no-bursts", action="store_true",
                   help="host and echo send frame by frame even where the bus takes bursts (default: bursts)")
    p.add_argument("--transport", choices=("slave", "master"), default=None,
                   help="instead: time CanTransport read/write of this side against its simulators in process "
                        "(default: the bus benchmark)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")


def run_args(args) -> int:
    """Run what the parsed options ask and print it (one JSON object with --json); the exit code. A bus that
    cannot be opened is a ConfigError naming --interface."""
    import can

    from teleop.errors import ConfigError, HardwareError

    try:
        return _run_args(args)
    except (can.CanInterfaceNotImplementedError, can.CanInitializationError, OSError, HardwareError) as exc:
        raise ConfigError(f"--interface = {args.interface!r}: its buses cannot be opened ({exc}); allowed: an "
                          f"installed python-can interface that reaches across processes (teleop_ipc, "
                          f"udp_multicast, socketcan with vcan0-vcan4)") from exc


def _run_args(args) -> int:
    if args.interface == "virtual" and args.transport is None:
        from teleop.errors import ConfigError

        raise ConfigError("--interface = 'virtual': python-can's virtual bus does not reach another process; "
                          "allowed here: teleop_ipc, udp_multicast, socketcan (virtual only with --transport)")
    if args.transport is not None:
        r = transport_cycle(args.transport, args.interface, args.cycles, args.rt_priority)
        if args.json:
            print(json.dumps(r))
        else:
            print(f"CanTransport {r['side']} on {r['interface']}, {r['cycles']} cycles: read p50 {r['read_us_p50']:.1f} us,"
                  f" write p50 {r['write_us_p50']:.1f} us, read + write p99 {r['read_write_us_p99']:.1f} us")
        return 0
    r = run(args.interface, args.buses, args.cycles, args.rt_priority, bursts=not args.no_bursts)
    if args.json:
        print(json.dumps(r))
    else:
        print(f"{r['interface']}, {r['buses']} buses, {r['cycles']} cycles, {r['frames_per_cycle']} frames per cycle"
              f"{'' if r['bursts'] else ', frame by frame'}:")
        print(f"  round trip  p50 {r['round_trip_us_p50']:7.1f} us   p99 {r['round_trip_us_p99']:7.1f} us")
        print(f"  read+write  p50 {r['read_write_us_p50']:7.1f} us   p99 {r['read_write_us_p99']:7.1f} us"
              f"   answers late {r['answers_late']}   CPU p50 {r['read_write_cpu_us_p50']:.1f} us")
        print(f"  per frame   send {r['send_us']:.2f} us   recv {r['recv_us']:.2f} us   recv of an empty bus "
              f"{r['recv_empty_us']:.2f} us")
        if "recv_raw_us" in r:
            print(f"  raw path    send {r['send_raw_us']:.2f} us   recv {r['recv_raw_us']:.2f} us")
        for warning in r["realtime_warnings"]:
            print(f"  warning: {warning}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m teleop.rt.bench_canbus", description=__doc__.splitlines()[0])
    add_arguments(p)
    from teleop.errors import TeleopError

    try:
        return run_args(p.parse_args(argv))
    except TeleopError as exc:
        print(f"bench_canbus: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
