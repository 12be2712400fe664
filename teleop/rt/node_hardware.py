"""A node's hardware start-up and power, around RobotHardware's lifecycle (teleop/drivers/robot_hardware.py).

Start-up (not real-time): configure, then cycles with the amplifiers commanded off until every joint has
reported a position (the core is configured at that measured pose), then activate. Each cycle the core says
whether it wants power; the node switches the amplifiers to match (`apply_power`): off is immediate, on again
(after a reset) goes through activate. A device fault moves the hardware to ERROR by itself.
"""

from __future__ import annotations

import numpy as np

from teleop.drivers.robot_hardware import HardwareReading, HardwareState, RobotHardware
from teleop.errors import HardwareError


def fault_text(hw: RobotHardware) -> str:
    """The hardware's fault as one line ('' when none): the device and the reason."""
    e = hw.error
    return "" if e is None else f"{e.device}: {e.reason}"


def bring_up(hw: RobotHardware, clock, period_ns: int, timeout_ns: int, stopping=lambda: False) -> HardwareReading:
    """configure(), read with the amplifiers off until every joint is fresh, then activate(); the reading the
    core is configured from. HardwareError when the devices do not answer in time or report a fault."""
    hw.configure()
    zeros = np.zeros(hw.n)
    t0 = clock.now_ns()
    deadline = t0
    seen = np.zeros(hw.n, dtype=bool)
    while True:
        t = clock.now_ns()
        reading = hw.read(t, period_ns)
        seen |= reading.joints_fresh
        if hw.state == HardwareState.ERROR:
            raise HardwareError(f"hardware fault during start-up: {fault_text(hw)}")
        if seen.all():
            break
        if stopping():
            raise HardwareError("stopped during start-up (SIGTERM or SIGINT) before the hardware was active")
        if t - t0 > timeout_ns:
            silent = [name for name, ok in zip(hw.names, seen) if not ok]
            raise HardwareError(f"no position from joint(s) {silent} within {timeout_ns / 1e6:g} ms of start-up "
                                f"({hw.cfg.transport}); are the devices (or `teleop sim-hw {hw.cfg.side}`) running?")
        hw.write(t, period_ns, zeros)
        deadline += period_ns
        clock.sleep_until(deadline)
    hw.activate()
    return reading


def apply_power(hw: RobotHardware, want_power: bool) -> None:
    """Match the amplifiers to what the core wants this cycle (not every call is real-time: activate sends the
    devices' enable sequence, which happens only when power comes back)."""
    state = hw.state
    if want_power:
        if state == HardwareState.INACTIVE:
            hw.activate()
    elif state == HardwareState.ACTIVE:
        hw.deactivate()


def power_down(hw: RobotHardware) -> None:
    """At the end of a run: amplifiers off, transport released (idempotent, never raises on a dead device)."""
    try:
        if hw.state == HardwareState.ACTIVE:
            hw.deactivate()
    except Exception:  # noqa: BLE001 - the transport's close below still runs; the fault is already logged
        pass
    hw.shutdown()
