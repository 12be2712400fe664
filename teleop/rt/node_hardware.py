"""A node's hardware start-up and power, around RobotHardware's lifecycle (teleop/drivers/robot_hardware.py).

Start-up (not real-time): configure, then cycles with the amplifiers commanded off until every joint has
reported a position; the node then configures its core at the measured pose and activates the hardware just
before its loop's first cycle, so that nothing slow (the real-time set-up) falls between power and control. Each cycle the core says
whether it wants power; the node switches the amplifiers to match (`apply_power`): off is immediate, on again
(after a reset) goes through activate. A device fault moves the hardware to ERROR by itself.
"""

from __future__ import annotations

import numpy as np

from teleop.drivers.robot_hardware import HardwareReading, HardwareState, RobotHardware
from teleop.errors import HardwareError

CONFIGURE_RETRY_NS = 200_000_000  # between two attempts to reach devices that did not answer


def fault_text(hw: RobotHardware) -> str:
    """The hardware's fault as one line ('' when none): the device and the reason."""
    e = hw.error
    return "" if e is None else f"{e.device}: {e.reason}"


class StartupStopped(Exception):
    """A stop (SIGTERM, SIGINT) asked for while the node waited for its devices: a clean end, not a failure."""


def configure_with_retry(configure, what: str, clock, timeout_ns: int, stopping=lambda: False) -> None:
    """configure() again every CONFIGURE_RETRY_NS while it raises HardwareError (the devices may come up after
    the node: a simulator started next, a board booting); HardwareError naming `what` after timeout_ns."""
    t0 = clock.now_ns()
    while True:
        try:
            configure()
            return
        except HardwareError as exc:
            if stopping():
                raise StartupStopped(f"stopped during start-up (SIGTERM or SIGINT) while {what} did not answer yet: "
                                     f"{exc}") from None
            if clock.now_ns() - t0 > timeout_ns:
                raise HardwareError(f"{what} did not come up within {timeout_ns / 1e6:g} ms of start-up "
                                    f"(node.startup_timeout_ms): {exc}") from None
            clock.sleep_until(clock.now_ns() + CONFIGURE_RETRY_NS)


def wait_for_positions(hw: RobotHardware, clock, period_ns: int, timeout_ns: int,
                       stopping=lambda: False) -> HardwareReading:
    """configure() (again every 0.2 s while the devices do not answer), then read each period with the amplifiers
    commanded off until the hardware has its angles (hw.has_positions: every joint fresh in one read, which
    activate() needs; on CAN the drives' TPDOs of one SYNC can straddle two reads while the devices come up, so
    every joint having answered in some read is not enough); the last reading. HardwareError when the devices do
    not answer in time or report a fault."""
    t0 = clock.now_ns()
    configure_with_retry(hw.configure, "the hardware", clock, timeout_ns, stopping)
    zeros = np.zeros(hw.n)
    deadline = t0
    seen = np.zeros(hw.n, dtype=bool)
    while True:
        t = clock.now_ns()
        reading = hw.read(t, period_ns)
        seen |= reading.joints_fresh
        if hw.state == HardwareState.ERROR:
            raise HardwareError(f"hardware fault during start-up: {fault_text(hw)}")
        if hw.has_positions:
            break
        if stopping():
            raise StartupStopped("stopped during start-up (SIGTERM or SIGINT) before the hardware was active")
        if t - t0 > timeout_ns:
            silent = [name for name, ok in zip(hw.names, seen) if not ok]
            if not silent:
                raise HardwareError(f"every joint reported a position within {timeout_ns / 1e6:g} ms of start-up, "
                                    f"but never all in one read ({hw.cfg.transport}): the devices do not answer "
                                    "each cycle's request together")
            raise HardwareError(f"no position from joint(s) {silent} within {timeout_ns / 1e6:g} ms of start-up "
                                f"({hw.cfg.transport}); are the devices (or `teleop sim-hw {hw.cfg.side}`) running?")
        hw.write(t, period_ns, zeros)
        deadline += period_ns
        clock.sleep_until(deadline)
    return reading


def apply_power(hw: RobotHardware, want_power: bool) -> None:
    """Match the amplifiers to what the core wants this cycle (not every call is real-time: activate sends the
    devices' enable sequence, which happens only when power comes back)."""
    state = hw.state
    if want_power:
        if state == HardwareState.INACTIVE:
            hw.activate()
    elif state == HardwareState.ACTIVE or hw.holding:
        hw.deactivate()


def power_down(hw: RobotHardware) -> None:
    """At the end of a run: amplifiers off, transport released (idempotent, never raises on a dead device)."""
    try:
        if hw.state == HardwareState.ACTIVE or hw.holding:
            hw.deactivate()
    except Exception:  # noqa: BLE001 - the transport's close below still runs; the fault is already logged
        pass
    hw.shutdown()
