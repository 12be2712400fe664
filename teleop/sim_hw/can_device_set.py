"""Every CAN device of one side's hardware config, simulated and served on its configured bus.

CanDeviceSet(hw, io, bus_factory) makes a Cia402DriveSim per drive (torque constant from the joint it moves)
and a Jr3BridgeSim for the JR3, opens the buses, and on each step(t_ns), without sleeping:
1. drains every bus and hands each frame to the devices on that bus in arrival order; a SYNC samples the
   robot (io.encoder_counts(), io.jr3_sample(), once per step) and triggers each device's answer;
2. lets time pass for every drive (heartbeat producer and consumer);
3. applies the drives' currents to the robot (io.apply(current_a, enabled)), so a drive that faults stops
   its motor within the step;
4. sends what the devices produced, less the frames an injected fault removes.

Faults from the config (FaultSchedule, times from the first step): amplifier_fault (target joint) puts its
drive in FAULT with EMCY 0x5000; heartbeat_loss (target drive) silences its heartbeat; frame_loss drops that
share of the frames on the target bus (or every bus); bus_silence sends nothing on the target bus (or every
bus). encoder_jump and jr3_saturation come from the SimulatedRobotIO and are passed on as the devices see
them. The sim-hw process steps it on wall-clock time and can select() on filenos() to answer a SYNC at once.
"""

from __future__ import annotations

from collections.abc import Callable

import can
import numpy as np

from teleop.drivers import can_setup
from teleop.drivers import cia402_codec as co
from teleop.drivers.can_frames import burst_sender, frame_reader
from teleop.drivers.hardware_config import BusConfig, HardwareConfig
from teleop.sim_hw.cia402_drive_sim import Cia402DriveSim
from teleop.sim_hw.fault_schedule import FaultSchedule
from teleop.sim_hw.jr3_bridge_sim import Jr3BridgeSim


class CanDeviceSet:
    """The simulated drives and JR3 bridge of `hw`, over the robot `io` (a SimulatedRobotIO)."""

    def __init__(self, hw: HardwareConfig, io, bus_factory: Callable[[BusConfig], can.BusABC] | None = None,
                 seed: int = 0, faults: FaultSchedule | None = None):
        self.hw = hw
        self.io = io
        self.faults = faults if faults is not None else FaultSchedule(hw.faults, seed)
        joints = {j.name: (k, j) for k, j in enumerate(hw.joints)}
        self.drives: list[tuple[str, Cia402DriveSim, int, str, str]] = []  # bus, sim, joint index, joint, name
        for d in hw.drives():
            k, j = joints[d.joint]
            self.drives.append((d.bus, Cia402DriveSim(d.node_id, j.torque_constant_nm_per_a), k, d.joint, d.name))
        jr3 = hw.jr3_device()
        self.jr3 = (jr3.bus, Jr3BridgeSim(jr3.node_id, hw.jr3.full_scale_force_n, hw.jr3.full_scale_moment_dnm)) \
            if jr3 is not None else None
        factory = bus_factory or can_setup.open_bus
        self.buses: dict[str, can.BusABC] = {}
        try:
            for b in hw.buses:
                self.buses[b.name] = factory(b)
        except Exception:
            self.close()
            raise
        self._next_frame = {name: frame_reader(b) for name, b in self.buses.items()}
        self._send_burst = {name: burst_sender(b) for name, b in self.buses.items()}
        self._on_bus = {name: [sim for bus, sim, *_ in self.drives if bus == name] for name in self.buses}
        self._current = np.zeros(hw.n_joints)
        self._enabled = np.zeros(hw.n_joints, dtype=bool)
        self._t0_ns: int | None = None
        # the host's cycle is complete with the SYNC of the last bus with a device in the host's order (it writes the
        # buses one after the other as hw.buses lists them, each its RPDOs and then its SYNC): then host_cycle_ns,
        # and the plant may step with every bus's currents (teleop/rt/sim_hw_runner.py). Keyed to that one bus, a
        # SYNC lost on another or two cycles drained at once cannot shift it; that bus silent leaves the plant on
        # its wall-clock rule
        self.host_cycle_ns: int | None = None
        device_buses = {bus for bus, *_ in self.drives} | ({self.jr3[0]} if self.jr3 else set())
        ordered = [b.name for b in hw.buses if b.name in device_buses]
        self._cycle_bus = ordered[-1] if ordered else None
        self._amp_faulted: set[str] = set()
        self.frames_dropped = 0
        """Frames an injected fault kept off the bus."""

    def filenos(self) -> list[int]:
        """Descriptors readable when a bus has a frame pending (for select between steps)."""
        return [b.fileno() for b in self.buses.values()]

    def step(self, t_ns: int) -> None:
        if self._t0_ns is None:
            self._t0_ns = t_ns
        t_s = (t_ns - self._t0_ns) * 1e-9
        self._inject(t_s)
        counts = None
        jr3_sample = None
        for name, bus in self.buses.items():
            drives = self._on_bus[name]
            bridge = self.jr3[1] if self.jr3 is not None and self.jr3[0] == name else None
            next_frame = self._next_frame[name]
            frame = next_frame()
            while frame is not None:
                cid, flags, data = frame
                if not flags:  # error, remote, extended and FD frames are nothing the devices answer
                    if cid == co.COB_SYNC:
                        if name == self._cycle_bus:
                            self.host_cycle_ns = t_ns
                        if counts is None:
                            counts = self.io.encoder_counts()
                        for bus_name, sim, k, _, _ in self.drives:
                            if bus_name == name:
                                sim.sync(t_ns, int(counts[k]))
                        if bridge is not None:
                            if jr3_sample is None:
                                jr3_sample = self.io.jr3_sample()
                            bridge.sync(t_ns, jr3_sample[0], jr3_sample[2])
                    else:
                        for sim in drives:
                            sim.receive(cid, data, t_ns)
                        if bridge is not None and cid & 0x780 != co.COB_HEARTBEAT:
                            bridge.receive(cid, data, t_ns)
                frame = next_frame()
        for _, sim, *_ in self.drives:
            sim.tick(t_ns)
        for _, sim, k, _, _ in self.drives:  # every step: a drive that faulted between SYNCs stops at once
            self._current[k] = sim.current_a
            self._enabled[k] = sim.enabled
        self.io.apply(self._current, self._enabled)
        self._flush(t_s)

    def _inject(self, t_s: float) -> None:
        f = self.faults
        if not f:
            return
        for _, sim, _, joint, name in self.drives:
            if name not in self._amp_faulted and f.active("amplifier_fault", t_s, joint) is not None:
                self._amp_faulted.add(name)
                sim.fault(co.EMCY_DEVICE_HARDWARE, co.ERR_REG_GENERIC)
            sim.heartbeat_silenced = f.active("heartbeat_loss", t_s, name) is not None

    def _flush(self, t_s: float) -> None:
        f = self.faults
        devices = [(bus, sim) for bus, sim, *_ in self.drives]
        if self.jr3 is not None:
            devices.append(self.jr3)
        bursts: dict[str, list[tuple[int, bytes]]] = {}
        for bus_name, dev in devices:
            if not dev.outbox:
                continue
            frames, dev.outbox = dev.outbox, []
            if f and f.active("bus_silence", t_s, bus_name) is not None:
                self.frames_dropped += len(frames)
                continue
            out = bursts.setdefault(bus_name, [])
            for frame in frames:
                if f and f.hit("frame_loss", t_s, bus_name):
                    self.frames_dropped += 1
                    continue
                out.append(frame)
        for bus_name, frames in bursts.items():  # each bus's answers back to back, as one burst
            if frames:
                self._send_burst[bus_name](frames)

    def close(self) -> None:
        """Shut every bus down; idempotent."""
        buses, self.buses = self.buses, {}
        for b in buses.values():
            b.shutdown()
