"""`teleop sim-hw`: one side's simulated robot served on its configured wire, in real time, until stopped.

The plant steps on the wall clock (CLOCK_MONOTONIC) in whole control periods, on a grid locked to the host's
cycles (teleop.sim_hw.plant_phase_lock): a host's cycle is answered with the state at its grid point, then the
plant steps the period after it, with the currents just commanded, so every reading holds exactly one period of
motion more than the last (half a period of margin for the host's jitter either way); the devices (the I/O board
simulator, or the CanDeviceSet of drives and the JR3 bridge) answer as soon as their socket or
bus has something, so a host sees the latency of a real device rather than of a polling loop. One thread:
the loop waits in select() on the devices' file descriptors with a timeout to the next plant period.
With a scenario's world (teleop.rt.sim_hw_scenario) the plant is stepped through it: the operator at the
master's handle, the objects at the slave's tool, and a row of ground truth per period.
"""

from __future__ import annotations

import select
import signal
import time
from dataclasses import dataclass, field

import numpy as np

from teleop.controllers.models import master_model, slave_model
from teleop.drivers.hardware_config import HardwareConfig, robot_config_path
from teleop.sim_hw.fault_schedule import FaultSchedule
from teleop.sim_hw.plant_phase_lock import PlantSchedule
from teleop.sim_hw.plant_io import PlantRobotIO


def side_model_and_home(hw: HardwareConfig, hw_path):
    """(RobotModel, home q [rad]) of the side a hardware file is for."""
    from teleop.rt.config import load_master_config, load_slave_config

    robot_path = robot_config_path(hw_path, hw)
    if hw.side == "master":
        from teleop.controllers.vishard10_kinematics import ViSHaRD10Kinematics

        model = master_model(load_master_config(robot_path))
        return model, ViSHaRD10Kinematics(model).home_q()
    cfg = load_slave_config(robot_path)
    model = slave_model(cfg)
    return model, slave_home_q(cfg, model)


def slave_home_q(cfg, model) -> np.ndarray:
    """The slave's start pose [rad]: its robot config's home, else the middle of its joint ranges."""
    home = cfg.robot.home_q_rad
    return np.array(home) if home is not None else 0.5 * (model.limits.position_min_rad + model.limits.position_max_rad)


def device_server(hw: HardwareConfig, io, faults: FaultSchedule, bus_factory=None):
    """The simulated devices of the side: the I/O board on its address, or every CAN device on its bus."""
    if hw.transport == "io_board":
        from teleop.sim_hw.io_board_sim import IoBoardSimulator

        return IoBoardSimulator(hw, io, faults)
    from teleop.sim_hw.can_device_set import CanDeviceSet

    return CanDeviceSet(hw, io, bus_factory, faults=faults)


def _filenos(server) -> list[int]:
    fn = getattr(server, "filenos", None)
    if fn is not None:
        return [f for f in fn() if f is not None and f >= 0]
    fileno = getattr(server, "fileno", None)
    return [fileno()] if fileno is not None else []


STALL_NS = 5_000_000  # a loop pass this much after the last one is a stall (the loop waits at most ~1.5 periods)
STALLS_KEPT = 50


@dataclass
class SimHwStats:
    plant_steps: int = 0
    device_steps: int = 0
    late_steps: int = 0  # plant periods caught up after the loop was late by more than one
    phase_shift_ns: int = 0  # the plant grid's shift in all, to keep it on the host's cycles
    host_cycles: int = 0  # host cycles answered (I/O board commands, SYNCs)
    cycles_without_step: int = 0  # host cycles after which the plant did not step (it was ahead: the host early)
    host_late_steps: int = 0  # plant steps made because the host's cycle was more than half a period late
    max_step_ns: int = 0  # the longest plant step (the periods of one catch-up together)
    max_gap_ns: int = 0  # the longest time between two passes of the loop
    # the loop's stalls longer than STALL_NS (it did not run: the machine's, not the robot's): how many, and the
    # first STALLS_KEPT as (CLOCK_MONOTONIC [ns] at their end, length [ns])
    stall_count: int = 0
    stalls: list = field(default_factory=list)

    def text(self) -> str:
        """The counters in words (sim-hw's last line)."""
        stalls = ""
        if self.stalls:
            ends = ", ".join(f"{t / 1e9:.3f} s ({g / 1e6:.1f} ms)" for t, g in self.stalls[:10])
            stalls = f", ending at CLOCK_MONOTONIC {ends}"
        return (f"{self.plant_steps} plant periods ({self.late_steps} caught up late, longest plant step "
                f"{self.max_step_ns / 1e6:.2f} ms, longest loop gap {self.max_gap_ns / 1e6:.2f} ms, plant grid shifted "
                f"{self.phase_shift_ns / 1e3:+.0f} us onto the host's cycles; {self.host_cycles} host cycles, "
                f"{self.cycles_without_step} without a plant step, {self.host_late_steps} plant steps for a late host; "
                f"{self.stall_count} stalls of the loop over {STALL_NS / 1e6:g} ms{stalls})")


class SimHwProcess:
    """The loop of `teleop sim-hw`: build with the hardware config, then run() until stop() (or SIGTERM)."""

    def __init__(self, hw: HardwareConfig, hw_path, seed: int = 0, make_world=None):
        """make_world(model, q0) -> a scenario world (teleop.sim_hw.scenario_side), or None: free space."""
        self.hw = hw
        model, q0 = side_model_and_home(hw, hw_path)
        self.faults = FaultSchedule(hw.faults, seed)
        self.world = None if make_world is None else make_world(model, q0)
        # the arm rests where it is until a host powers it (parked on its gravity currents), as a robot on its
        # brakes waits for its node: the node's first reading is the home pose, whenever it starts
        park = model.gravity_torque(q0) * model.limits.amp_per_torque_nm
        self.io = PlantRobotIO(hw, model, q0, faults=self.faults, seed=seed, park_current_a=park,
                                 world=self.world)
        self.server = device_server(hw, self.io, self.faults)
        self.camera_head = None
        if hw.camera_head is not None:  # the slave's camera head on its own bus, stepped with the plant
            from teleop.sim_hw.camera_head_served import ServedCameraHead

            try:
                self.camera_head = ServedCameraHead(hw.camera_head, hw.period_ns, self.faults)
            except Exception:
                self.server.close()
                raise
        self.stats = SimHwStats()
        self._running = False

    def describe(self) -> str:
        head = self.hw.camera_head
        tail = f", camera head on {head.interface}:{head.channel}" if head is not None else ""
        if self.hw.transport == "io_board":
            b = self.hw.io_board
            return f"I/O board on udp {b.host}:{b.port}" + tail
        return "CAN " + ", ".join(f"{b.name}={b.interface}:{b.channel}" for b in self.hw.buses) + tail

    def stop(self, *_):
        self._running = False

    def _step_plant(self, now: int, to_ns: int) -> int:
        """The plant's whole periods up to to_ns [ns, plant time] (none if the next one ends after it); returns
        how many."""
        n = self.io.step(to_ns)
        if n <= 0:
            return 0
        self.stats.max_step_ns = max(self.stats.max_step_ns, time.monotonic_ns() - now)
        self.stats.plant_steps += n
        self.stats.late_steps += n - 1
        if self.camera_head is not None:
            self.camera_head.step(now)
        return n

    def run(self, duration_s: float | None = None, on_ready=None) -> SimHwStats:
        """Serve until stop() or SIGTERM/SIGINT (or duration_s of wall time); on_ready() once serving."""
        previous = {s: signal.signal(s, self.stop) for s in (signal.SIGTERM, signal.SIGINT)}
        period = self.hw.period_ns
        try:  # whatever fails from here, the devices' sockets and buses are closed
            fds = _filenos(self.server)
            self._running = True
            t0 = time.monotonic_ns()
            end = None if duration_s is None else t0 + int(duration_s * 1e9)
            self.io.step(t0)
            self.server.step(t0)
            schedule = PlantSchedule(period)
            host_cycle = None  # when the host's newest cycle was answered
            last_pass = time.monotonic_ns()
            if on_ready is not None:
                on_ready()
            while self._running:
                now = time.monotonic_ns()
                gap = now - last_pass
                self.stats.max_gap_ns = max(self.stats.max_gap_ns, gap)
                if gap > STALL_NS:
                    self.stats.stall_count += 1
                    if len(self.stats.stalls) < STALLS_KEPT:
                        self.stats.stalls.append((now, gap))
                last_pass = now
                if end is not None and now >= end:
                    break
                behind = schedule.due(now, self.io.t_ns)
                if behind is not None:
                    stepped = self._step_plant(now, behind)
                    if schedule.host_seen:
                        self.stats.host_late_steps += stepped
                self.server.step(now)
                self.stats.device_steps += 1
                cycle = getattr(self.server, "host_cycle_ns", None)
                if cycle is not None and cycle != host_cycle:  # answered: now the period after it
                    host_cycle = cycle
                    shift, to_ns = schedule.host_cycle(cycle, self.io.t_ns)
                    self.io.t_ns += shift
                    self.stats.phase_shift_ns += shift
                    self.stats.host_cycles += 1
                    if not self._step_plant(now, to_ns):
                        self.stats.cycles_without_step += 1
                timeout = max(0.0, (schedule.wake_ns(self.io.t_ns) - time.monotonic_ns()) * 1e-9)
                if fds:
                    try:
                        select.select(fds, [], [], timeout)
                    except InterruptedError:
                        pass
                else:
                    time.sleep(min(timeout, 0.0002))
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
            self.server.close()
            if self.camera_head is not None:
                self.camera_head.close()
            if hasattr(self.world, "close"):  # a scenario's trackers
                self.world.close()
        return self.stats
