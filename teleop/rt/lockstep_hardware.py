"""A side of the lockstep simulation through its real HAL: RobotHardware over the I/O board transport (loopback
UDP) or CanTransport (python-can's `virtual` bus), against the in-process device simulators on the virtual clock
(`sim.hardware = "io_board"` or `"can"`; the default "plant" reads the plant directly).

Per cycle, as a node runs it with the devices in its own process:
  begin(t)  the plant and the devices advance to t (PlantRobotIO.step, then the devices answer what is due)
  read(t)   RobotHardware.read -> SideSensing (joint angles decoded from counts, the JR3's counts through its
            calibration with the tool's gravity removed, the amplifiers' status; a device fault as one line)
  write(t)  RobotHardware.write of the core's torques (or the amplifiers commanded off when the core wants no
            power); the HAL is activated once every joint has a reading and the core asks for power; the devices
            then see the cycle's commands.
The plants are the simulation's own (the operator on the master's handle, the environment on the slave's tool),
stepped by PlantRobotIO's period hook; the JR3 models carry the tool's weight as the real sensor does. A device
fault moves RobotHardware to ERROR, which commands every amplifier off (drivers/robot_hardware.py); the core goes
to FAULT in the same cycle, naming the device and cause, and the run goes on.
"""

from __future__ import annotations

import os
import socket
from dataclasses import replace
from pathlib import Path

import numpy as np

from teleop.controllers.side_io import SideSensing
from teleop.drivers.hardware_config import HardwareConfig, load_hardware_config, with_can_buses
from teleop.drivers.robot_hardware import HardwareState, RobotHardware
from teleop.errors import ConfigError, HardwareError
from teleop.sim_hw.fault_schedule import FaultSchedule
from teleop.sim_hw.plant_io import PlantRobotIO

HARDWARE_KINDS = ("plant", "io_board", "can")
# cycles of the HAL's bring-up before the run's first cycle (configure, then reads with the amplifiers off until
# every joint has a position): the devices' clock runs this far ahead of the run's, and the plants rest meanwhile
BRING_UP_CYCLES = 10
# the shipped hardware files of each side and transport (config/hardware/)
HARDWARE_DIR = Path(__file__).resolve().parents[2] / "config" / "hardware"


def hardware_path(side: str, kind: str) -> Path:
    return HARDWARE_DIR / f"{side}_{kind}.toml"


_serial = 0


def side_hardware(side: str, kind: str, faults=()) -> tuple[HardwareConfig, socket.socket | None]:
    """The shipped hardware config of `side` over `kind` with `faults` injected (their at_s from the run's start,
    after the bring-up), on this process's loopback (the board simulator's bound socket, returned) or python-can
    `virtual` buses of their own names."""
    global _serial
    if kind not in ("io_board", "can"):
        raise ConfigError(f"sim.hardware = {kind!r}: allowed {', '.join(repr(k) for k in HARDWARE_KINDS)}")
    hw = load_hardware_config(hardware_path(side, kind))
    bring_up_s = BRING_UP_CYCLES * hw.period_ns * 1e-9
    hw = replace(hw, faults=tuple(replace(f, at_s=f.at_s + bring_up_s) for f in faults))
    if kind == "can":
        _serial += 1
        return with_can_buses(hw, "virtual", f"lockstep{os.getpid()}-{_serial}-{side}-"), None
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return replace(hw, io_board=replace(hw.io_board, host="127.0.0.1", port=sock.getsockname()[1])), sock


class HalSide:
    """One side's RobotHardware and device simulators (from side_hardware) over the simulation's plant and JR3."""

    def __init__(self, hw: HardwareConfig, sock, model, q0, plant, jr3, period_step, seed: int = 0):
        self.side, self.kind = hw.side, hw.transport
        self._sock = sock
        self.hw = hw
        schedule = FaultSchedule(hw.faults, seed)
        self.io = PlantRobotIO(hw, model, q0, faults=schedule, seed=seed, plant_instance=plant, jr3_instance=jr3,
                               period_step=period_step)
        if self.kind == "io_board":
            from teleop.drivers.io_board_transport import IoBoardTransport
            from teleop.sim_hw.io_board_sim import IoBoardSimulator

            self.devices = IoBoardSimulator(hw, self.io, sock=self._sock)
            transport = IoBoardTransport(hw, idle=self._idle)
        else:
            from teleop.drivers.can_transport import CanTransport
            from teleop.sim_hw.can_device_set import CanDeviceSet

            self.devices = CanDeviceSet(hw, self.io, faults=FaultSchedule(hw.faults, seed))
            transport = CanTransport(hw, idle=self._idle)
        self.t_ns = 0
        self.hardware = RobotHardware(hw, transport, model)
        self.hardware.configure()  # the devices answer the set-up from the idle hook, on the virtual clock
        self._fault = ""
        self._can_activate = False
        self.offset_ns = BRING_UP_CYCLES * hw.period_ns  # the run's t = 0 on the devices' clock
        zeros = np.zeros(hw.n_joints)
        for k in range(BRING_UP_CYCLES):
            t = k * hw.period_ns
            self._advance(t)
            fresh = self.hardware.read(t, hw.period_ns).joints_fresh.all()
            self.hardware.write(t, hw.period_ns, zeros)
            self.devices.step(t)
        if not fresh:
            raise HardwareError(f"{hw.side}: no position of every joint from the {hw.transport} simulators within "
                                f"{BRING_UP_CYCLES} cycles")
        self._can_activate = True

    def _idle(self):
        self.devices.step(self.t_ns)

    def _advance(self, t_hal_ns: int) -> None:
        self.t_ns = t_hal_ns
        self.io.step(t_hal_ns)
        self.devices.step(t_hal_ns)

    def read(self, t_ns: int, period_ns: int) -> SideSensing:
        """The devices advance to the run's t_ns, then the HAL reads them; a device fault as one line."""
        t = t_ns + self.offset_ns
        self._advance(t)
        r = self.hardware.read(t, period_ns)
        if r.faults and not self._fault:
            f = r.faults[0]
            self._fault = f"{f.device}: {f.reason}"
        return SideSensing(t_ns, r.q_rad, r.wrench_sensor, r.powered,
                           self._fault if r.state == HardwareState.ERROR else "")

    def write(self, t_ns: int, period_ns: int, tau_nm: np.ndarray, power: bool) -> None:
        """The core's torques to the amplifiers (activating the HAL once it may), then the devices see them."""
        h = self.hardware
        t = t_ns + self.offset_ns
        if power and h.state == HardwareState.INACTIVE and self._can_activate:
            h.activate()
        elif not power and (h.state == HardwareState.ACTIVE or h.holding):
            h.deactivate()
        h.write(t, period_ns, tau_nm)
        self.devices.step(t)

    def close(self) -> None:
        try:
            self.hardware.shutdown()
        finally:
            self.devices.close()  # the board simulator closes its socket
