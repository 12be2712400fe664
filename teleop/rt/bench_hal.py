"""`teleop bench hal`: full cycles of RobotHardware read + write against the simulated devices, per side.

Each backend serves a side's devices as it would in the hardware-in-the-loop setup: the I/O board and the CAN
stand-in through `teleop sim-hw` in its own process, kept off the host loop's CPU as the lab's devices are
hardware of their own (the host's socket or bus work is what is timed; `placement` in the JSON), the
python-can `virtual` bus with the devices stepped in this process. The host loop runs at the configured period
on the wall clock, holds the joints where they are (PD + gravity, not timed) and times read() + write() only,
twice: sleeping to each cycle's deadline as the node does (the budget's figure), then busy-waiting to each
deadline (the same cycles with the CPU never idle: the cost back to back). Beside them, the wake floor
(bench_wake.py): a bare recv + send of one datagram to another process in the same loop, the least any cycle
pays here. frames_per_cycle: datagrams or CAN frames the host sent and received, per cycle.
"""

from __future__ import annotations

import dataclasses
import gc
import os
import socket
import time
from pathlib import Path

import numpy as np

from teleop.drivers.hardware_config import load_hardware_config
from teleop.drivers.robot_hardware import RobotHardware
from teleop.rt.sim_hw_runner import side_model_and_home

BUDGET_P50_US = 100.0
BUDGET_P99_US = 250.0
HW_DIR = Path("config/hardware")
WARMUP_CYCLES = 200
SIM_RT_PRIORITY = 70  # the simulated devices run as real-time as the host (80), below it: a board answers at once


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _BoardBackend:
    """The I/O board over loopback UDP, the board simulated by `teleop sim-hw` in its own process."""

    name = "io_board"

    def __init__(self, side: str, hw_dir: Path):
        from teleop.drivers.io_board_transport import IoBoardTransport
        from teleop.rt.sim_hw_child import SimHwChild

        path = hw_dir / f"{side}_io_board.toml"
        hw = load_hardware_config(path)
        port = _free_udp_port()
        # a shared machine can stall either process for tens of ms: a longer watchdog keeps the bench running
        hw = dataclasses.replace(hw, io_board=dataclasses.replace(hw.io_board, port=port, watchdog_ms=500),
                                 position_timeout_ms=500, jr3_timeout_ms=500)
        self.child = SimHwChild(side, path, ("--board-port", str(port), "--rt-priority", str(SIM_RT_PRIORITY),
                                             "--without-camera-head"))  # the arm's HAL is what is timed
        self.hw, self.path = hw, path
        self.transport = IoBoardTransport(hw)

    def step(self, t_ns: int) -> None:
        pass

    def frames(self) -> int:
        c = self.transport.counters
        return c["commands"] + c["states"] + sum(v for k, v in c.items() if k.startswith("dropped_"))

    def close(self) -> None:
        self.transport.close()
        self.child.close()
        self.log = self.child.stderr_text.strip()


def _can_config(side: str, hw_dir: Path, interface: str, prefix: str):
    from teleop.drivers.hardware_config import with_can_buses

    path = hw_dir / f"{side}_can.toml"
    hw = with_can_buses(load_hardware_config(path), interface, prefix)
    # a shared machine can stall either process for tens of ms: longer supervision keeps the bench running
    # (drive heartbeats every 200 ms, set by the host over SDO 0x1017)
    devices = tuple(dataclasses.replace(d, heartbeat_ms=200) if d.role == "drive" else d for d in hw.devices)
    return path, dataclasses.replace(hw, devices=devices, position_timeout_ms=500, jr3_timeout_ms=500,
                                     host_heartbeat_timeout_ms=1000)


class _CanProcessBackend:
    """The CAN transport against `teleop sim-hw` in its own process (drives and JR3 bridge on every bus)."""

    interface = "teleop_ipc"
    prefix = "bench-"

    def __init__(self, side: str, hw_dir: Path):
        import tempfile

        from teleop.drivers.can_transport import CanTransport
        from teleop.rt.sim_hw_child import SimHwChild

        self._dir = tempfile.TemporaryDirectory(prefix="teleop-bench-can-")
        self._old = os.environ.get("TELEOP_CAN_IPC_DIR")
        os.environ["TELEOP_CAN_IPC_DIR"] = self._dir.name  # this run's buses meet no other's
        self.path, self.hw = _can_config(side, hw_dir, self.interface, self.prefix)
        self.child = SimHwChild(side, self.path, ("--can-interface", self.interface, "--can-channel-prefix",
                                                  self.prefix, "--rt-priority", str(SIM_RT_PRIORITY),
                                                  "--without-camera-head"))
        self.transport = CanTransport(self.hw)

    def step(self, t_ns: int) -> None:
        pass

    def frames(self) -> int:
        c = self.transport._counters
        return c["tx_frames"] + c["rx_frames"]

    def close(self) -> None:
        self.transport.close()
        self.child.close()
        self.log = self.child.stderr_text.strip()
        if self._old is None:
            os.environ.pop("TELEOP_CAN_IPC_DIR", None)
        else:
            os.environ["TELEOP_CAN_IPC_DIR"] = self._old
        self._dir.cleanup()


class _SocketcanBackend(_CanProcessBackend):
    """The same on SocketCAN vcan0-vcan4 (bus canN on vcanN)."""

    interface = "socketcan"
    prefix = "v"


class _VirtualBackend:
    """The CAN transport and the simulated devices in this process on python-can's `virtual` bus; the devices
    answer between the host's cycles (their time is not timed)."""

    def __init__(self, side: str, hw_dir: Path):
        from teleop.drivers.can_transport import CanTransport
        from teleop.sim_hw.can_device_set import CanDeviceSet
        from teleop.sim_hw.plant_io import PlantRobotIO

        self.path, self.hw = _can_config(side, hw_dir, "virtual", f"bench{os.getpid()}-")
        model, q0 = side_model_and_home(self.hw, self.path)
        self.io = PlantRobotIO(self.hw, model, q0)
        self.devices = CanDeviceSet(self.hw, self.io)
        self._t = time.monotonic_ns()
        self.transport = CanTransport(self.hw, idle=lambda: self.devices.step(self._t))

    def step(self, t_ns: int) -> None:
        self._t = t_ns
        self.io.step(t_ns)
        self.devices.step(t_ns)

    def frames(self) -> int:
        c = self.transport._counters
        return c["tx_frames"] + c["rx_frames"]

    def close(self) -> None:
        self.transport.close()
        self.devices.close()


BACKENDS = {"io_board": _BoardBackend, "teleop_ipc": _CanProcessBackend, "virtual": _VirtualBackend,
            "socketcan": _SocketcanBackend}


def available_backends() -> dict[str, str]:
    """Every backend name -> '' when it can run here, else why not."""
    out = {name: "" for name in BACKENDS}
    missing = [f"vcan{i}" for i in range(5) if not Path(f"/sys/class/net/vcan{i}").exists()]
    if missing:
        out["socketcan"] = f"{', '.join(missing)} do not exist (sudo scripts/vcan-up.sh creates them)"
    return out


def _device_cpus() -> set[int]:
    """The CPUs of the simulated devices: every one but the host loop's (the last), as the lab's devices are
    hardware of their own; all of them on a machine with one."""
    cpus = sorted(os.sched_getaffinity(0))
    return set(cpus[:-1]) or set(cpus)


def start_backend(backend_cls, side: str, hw_dir: Path):
    """The backend of one side, its simulator process (if any) started on _device_cpus(): it inherits the
    affinity this process has while starting it, restored after."""
    from teleop.rt.placement import inherited_affinity

    with inherited_affinity(_device_cpus()):
        return backend_cls(side, hw_dir)


def _hold_gains(model, q0):
    import pinocchio as pin

    m = np.diag(pin.crba(model.model, model.model.createData(), q0)).copy()
    w = 10.0
    return w * w * m, 2 * 0.9 * w * m


PROGRESS_EVERY = 250  # cycles between two progress updates (outside the timed part)


def _timed_cycles(hw, backend, model, target, kp, kd, cycles: int, clock, t0_ns: int, period: int, last_read,
                  progress):
    """read + write [ns] and the transport's share of read [ns] of each cycle (warm-up included), on the grid
    t0 + k period of `clock`. Each cycle's time is its wake-up time, as the node passes it to its hardware (a
    period apart plus the lateness: the encoder's update for any interval, not only one period's)."""
    times = np.zeros(cycles + WARMUP_CYCLES, dtype=np.int64)
    transport_read = np.zeros(cycles + WARMUP_CYCLES, dtype=np.int64)
    sleep_until = clock.sleep_until
    deadline = t0_ns
    for k in range(cycles + WARMUP_CYCLES):
        deadline += period
        sleep_until(deadline)
        wake = clock.now_ns()
        backend.step(wake)
        a = time.perf_counter_ns()
        r = hw.read(wake, period)
        b = time.perf_counter_ns()
        tau = kp * (target - r.q_rad) - kd * r.dq_rad_s  # the controller's share is not timed
        tau += model.gravity_torque(r.q_rad)
        c = time.perf_counter_ns()
        hw.write(wake, period, tau)
        d = time.perf_counter_ns()
        times[k] = (b - a) + (d - c)
        transport_read[k] = last_read[0]
        if k % PROGRESS_EVERY == PROGRESS_EVERY - 1:
            progress(PROGRESS_EVERY)
    progress((cycles + WARMUP_CYCLES) % PROGRESS_EVERY)
    return times, transport_read, deadline


def bench_side(backend_cls, side: str, cycles: int, hw_dir: Path, make_realtime=None, progress=None) -> dict:
    """Time `cycles` cycles of read + write of one side in a 1 kHz loop that sleeps to each deadline (the
    node's loop: the budget's figure), then as many with a loop that busy-waits to each deadline instead (the
    same cycles, the CPU never idle: the cost back to back); returns p50/p99 [us] of both and frames per cycle.
    make_realtime: called once the devices run, before the timed loops; returns a RealtimeReport.
    progress(n): told every PROGRESS_EVERY cycles done."""
    from teleop.rt.clocks import MonotonicClock
    from teleop.rt.realtime import restore_normal_scheduling

    backend = start_backend(backend_cls, side, hw_dir)
    rt = None
    try:
        model, q0 = side_model_and_home(backend.hw, backend.path)
        # the simulators may answer tens of ms late on a loaded machine: a wide jump check (no false fault)
        hw = RobotHardware(backend.hw, backend.transport, model, jump_slack_s=0.1)
        hw.configure()
        period = backend.hw.period_ns
        for _ in range(100):  # cycles with the amplifiers off until every joint has a position
            t = time.monotonic_ns()
            backend.step(t)
            r = hw.read(t, period)
            if r.joints_fresh.all():
                break
            hw.write(t, period, np.zeros(hw.n))
            time.sleep(period * 1e-9)
        hw.activate()
        target = r.q_rad.copy()
        kp, kd = _hold_gains(model, target)
        rt = make_realtime() if make_realtime is not None else None
        inner_read = backend.transport.read
        last = [0]

        def timed_read(t_ns, period_ns):  # the transport's share of read(), timed inside it
            a = time.perf_counter_ns()
            sample = inner_read(t_ns, period_ns)
            last[0] = time.perf_counter_ns() - a
            return sample

        backend.transport.read = timed_read
        gc.collect()
        gc.freeze()
        gc.disable()
        out = {}
        try:
            f0 = backend.frames()
            t = time.monotonic_ns()
            for wait in ("abstime", "spin"):
                clock = MonotonicClock(wait, period if wait == "spin" else 0)
                times, transport, t = _timed_cycles(hw, backend, model, target, kp, kd, cycles, clock, t, period,
                                                    last, progress or (lambda n: None))
                us = times[WARMUP_CYCLES:] / 1e3
                out[wait] = {"p50": float(np.percentile(us, 50)), "p99": float(np.percentile(us, 99)),
                             "max": float(us.max()),
                             "transport_read_p50": float(np.percentile(transport[WARMUP_CYCLES:] / 1e3, 50))}
            frames = backend.frames() - f0
        finally:
            gc.enable()
            gc.unfreeze()
        state = hw.state.value
        error = hw.error
        hw.shutdown()
        return {**out["abstime"], "busy": out["spin"],
                "frames_per_cycle": frames / (2 * (cycles + WARMUP_CYCLES)), "state": state,
                "error": None if error is None else f"{error.device}: {error.reason}",
                "realtime": rt.as_dict() if rt is not None else None}
    finally:
        if rt is not None:
            restore_normal_scheduling(rt)
        backend.close()


def floor_of_wake(cycles: int, period_ns: int, make_realtime=None, progress=None) -> dict:
    """The bare sleep + recv + send of one datagram from another process (bench_wake.py), slept and busy."""
    from teleop.rt.bench_wake import wake_floor
    from teleop.rt.realtime import restore_normal_scheduling

    rt = make_realtime() if make_realtime is not None else None
    try:
        out = {}
        for wait in ("abstime", "spin"):
            # the echo where the devices' simulators run: the floor under the same placement as the HAL's figures
            us = wake_floor(cycles, period_ns, wait, echo_cpus=_device_cpus()) / 1e3
            out[wait] = (float(np.percentile(us, 50)), float(np.percentile(us, 99)))
            if progress is not None:
                progress(cycles + WARMUP_CYCLES)
        return out
    finally:
        if rt is not None:
            restore_normal_scheduling(rt)


def run(backend_names: list[str], cycles: int, hw_dir: Path = HW_DIR, realtime: bool = True,
        dma_latency: bool = True, progress_stream=None) -> list[dict]:
    """One result object per backend (the JSON keys of README). With `realtime`, the host loop runs as the
    node's does: SCHED_FIFO, memory locked, pinned to the last CPU (each where permitted; reported). With
    `dma_latency`, /dev/cpu_dma_latency is held at 0 over the whole run (no idle state deeper than polling: a
    node may ask for it with realtime.cpu_dma_latency_us = 0). A progress line goes to `progress_stream` (default
    stderr) when it is a terminal.

    `<side>_read_write_us_p50/p99` are the budget's figures: read + write in the 1 kHz loop that sleeps to each
    deadline. `<side>_read_write_busy_us_*` are the same cycles with a busy-wait to each deadline (the CPU never
    idles: the cost back to back). `wake_floor_us_*` is the bare recv + send of one datagram to another process
    in the same sleeping loop (`wake_floor_busy_us_*` busy-waiting), and `<side>_read_write_net_us_p50` the
    median read + write minus the floor's median: what the HAL adds to the least any cycle on this machine costs.
    """
    from teleop.rt.bench_control import platform_jitter
    from teleop.rt.realtime import CpuDmaLatency, apply_realtime

    def make_realtime():
        return apply_realtime(cpus=(max(os.sched_getaffinity(0)),))

    from teleop.rt.progress import ProgressBar

    latency = CpuDmaLatency(0) if dma_latency else None
    # per backend: two sides of two timed runs, and the floor's two; redrawn at most once a second, so that a
    # cycle the drawing disturbs stays well beyond the p99 (1 in 1000)
    bar = ProgressBar("bench hal", stream=progress_stream, min_interval_s=1.0)
    total = len(backend_names) * 6 * (cycles + WARMUP_CYCLES)
    done = [0]

    def progress(n: int) -> None:
        done[0] += n
        bar.update(min(done[0], total), total)

    try:
        return [_run_backend(name, cycles, hw_dir, make_realtime if realtime else None,
                             latency is not None and latency.fd is not None, platform_jitter, progress)
                for name in backend_names]
    finally:
        bar.close()
        if latency is not None:
            latency.close()


def _run_backend(name: str, cycles: int, hw_dir: Path, make_realtime, dma_held: bool, platform_jitter,
                 progress) -> dict:
    """The result object of one backend: both sides, then the wake floor, in the same minutes."""
    fixed_work = platform_jitter(500)  # the machine's speed now: compare runs by it (README)
    sides = {}
    for side in ("slave", "master"):
        # the simulator process is started before the host takes its CPU, so it is not pinned with it
        sides[side] = bench_side(BACKENDS[name], side, cycles, hw_dir, make_realtime, progress)
    period = load_hardware_config(hw_dir / "slave_io_board.toml").period_ns
    floor = floor_of_wake(cycles, period, make_realtime, progress)
    r = {"backend": name, "cycles": cycles,
         "budget_figure": "<side>_read_write_us_p50/p99: read + write in a 1 kHz loop that sleeps to each deadline"}
    for side, v in sides.items():
        r[f"{side}_read_write_us_p50"] = round(v["p50"], 1)
        r[f"{side}_read_write_us_p99"] = round(v["p99"], 1)
        r[f"{side}_read_write_us_max"] = round(v["max"], 1)
        r[f"{side}_read_write_busy_us_p50"] = round(v["busy"]["p50"], 1)
        r[f"{side}_read_write_busy_us_p99"] = round(v["busy"]["p99"], 1)
        r[f"{side}_read_write_net_us_p50"] = round(v["p50"] - floor["abstime"][0], 1)
    r.update({
        "wake_floor_us_p50": round(floor["abstime"][0], 1), "wake_floor_us_p99": round(floor["abstime"][1], 1),
        "wake_floor_busy_us_p50": round(floor["spin"][0], 1),
        "wake_floor_busy_us_p99": round(floor["spin"][1], 1),
        "frames_per_cycle": round((sides["slave"]["frames_per_cycle"] + sides["master"]["frames_per_cycle"]) / 2, 2),
        "frames_per_cycle_by_side": {s: round(v["frames_per_cycle"], 2) for s, v in sides.items()},
        "transport_read_us_p50_by_side": {s: round(v["transport_read_p50"], 1) for s, v in sides.items()},
        "transport_read_busy_us_p50_by_side": {s: round(v["busy"]["transport_read_p50"], 1)
                                               for s, v in sides.items()},
        "hardware_state": {s: v["state"] for s, v in sides.items()},
        "hardware_error": {s: v["error"] for s, v in sides.items()},
        "budget_p50_us": BUDGET_P50_US, "budget_p99_us": BUDGET_P99_US,
        "within_budget": all(v["p50"] <= BUDGET_P50_US and v["p99"] <= BUDGET_P99_US for v in sides.values()),
        "cpus": os.cpu_count(),
        "placement": {"host": [max(os.sched_getaffinity(0))] if make_realtime else sorted(os.sched_getaffinity(0)),
                      "devices": sorted(_device_cpus())},
        "platform_fixed_work_us_p50": round(fixed_work.p50_us, 1),
        "realtime": None if sides["slave"]["realtime"] is None else {**sides["slave"]["realtime"],
                                                                    "cpu_dma_latency_held": dma_held},
    })
    return r
