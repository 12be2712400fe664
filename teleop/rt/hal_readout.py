"""Reading a side's devices through the HAL without powering anything: the cycles behind `teleop diag encoders`
and `teleop diag jr3`.

The hardware is configured (CAN: SDO set-up, NMT START, then SYNC every cycle; I/O board: command datagrams)
and never activated: every write() commands the amplifiers off, which keeps the devices' watchdogs fed.
`jr3_only_config` cuts a CAN config down to the JR3 and its bus, so the JR3 can be read where it is the only
device answering (without the joints, the tool's weight cannot be removed: that needs the arm's pose).

`run_cycles(hardware, pacer, n, on_reading)` runs n cycles of read + write(zeros) on the pacer's clock (a
WallClock here; the tests' lockstep rigs have the same four methods) and stops early when on_reading says so.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from teleop.drivers.hardware_config import HardwareConfig
from teleop.drivers.robot_hardware import HardwareReading, RobotHardware

WRENCH_KEYS = ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm")


class WallClock:
    """Cycles of period_ns on time.monotonic_ns, slept to (a diagnostic, not a control loop)."""

    def __init__(self, period_ns: int):
        self.period_ns = period_ns
        self._t0 = time.monotonic_ns()

    def clock(self, k: int) -> int:
        return self._t0 + k * self.period_ns

    def wait_until(self, t_ns: int) -> None:
        delay_s = (t_ns - time.monotonic_ns()) * 1e-9
        if delay_s > 0:
            time.sleep(delay_s)

    def begin_cycle(self, t_ns: int) -> None:
        pass

    def end_cycle(self, t_ns: int) -> None:
        pass


def run_cycles(hardware: RobotHardware, pacer, n_cycles: int | None, on_reading: Callable[[int, HardwareReading], bool],
               start: int = 0) -> int:
    """Cycles start.. of read -> on_reading(k, reading) -> write(zeros) (amplifiers off) until n_cycles have run
    (None: until on_reading returns True or KeyboardInterrupt); returns the next cycle index."""
    zeros = np.zeros(hardware.n)
    period_ns = hardware.cfg.period_ns
    k = start
    while n_cycles is None or k < start + n_cycles:
        t = pacer.clock(k)
        pacer.wait_until(t)
        pacer.begin_cycle(t)
        reading = hardware.read(t, period_ns)
        stop = on_reading(k, reading)
        hardware.write(t, period_ns, zeros)
        pacer.end_cycle(t)
        k += 1
        if stop:
            break
    return k


def jr3_only_config(cfg: HardwareConfig) -> HardwareConfig:
    """A CAN config with only the JR3 and its bus: no drive is set up, no joint read."""
    jr3 = cfg.jr3_device()
    return dataclasses.replace(cfg, joints=(), devices=(jr3,), buses=(cfg.bus(jr3.bus),),
                               calibration=dataclasses.replace(cfg.calibration, encoder_offset_counts=(),
                                                               encoder_direction=()))


def wrench_dict(wrench: np.ndarray) -> dict[str, float]:
    return {key: float(v) for key, v in zip(WRENCH_KEYS, wrench)}


@dataclasses.dataclass
class ReadoutSummary:
    """What N cycles saw: the last fresh values, how many cycles had them, and every fault (device: reason)."""

    cycles: int = 0
    fresh_cycles: int = 0
    errors: list[str] = dataclasses.field(default_factory=list)

    def take_faults(self, reading: HardwareReading) -> None:
        self.errors.extend(f"{f.device}: {f.reason}" for f in reading.faults)


WARMUP_CYCLES = 500
"""Cycles to wait, after configure, for the first value of every device read (the first SYNC or command
datagram goes out in the first write; a simulator in another process on a loaded machine answers late)."""


def warm_up(hardware: RobotHardware, pacer, ready: Callable[[HardwareReading], bool],
            max_cycles: int = WARMUP_CYCLES) -> tuple[int, HardwareReading | None]:
    """Cycles until ready(reading) (True: (next cycle, that reading)) or max_cycles ((next cycle, None))."""
    got: list[HardwareReading] = []

    def on_reading(k, reading):
        if ready(reading):
            got.append(reading)
            return True
        return False

    k = run_cycles(hardware, pacer, max_cycles, on_reading)
    return k, (got[0] if got else None)


def read_encoders(hardware: RobotHardware, pacer, n_cycles: int | None,
                  on_line: Callable[[dict], None] | None = None, line_every: int = 100) -> dict:
    """Configure `hardware` (never activated), wait for every joint's first position, then n_cycles (None: until
    KeyboardInterrupt) of readings; on_line(result so far) every line_every cycles. The result: `q_rad` per
    joint name (the newest position, None where none came), `cycles`, `fresh_cycles` (every joint new),
    `errors` ("device: reason"), `ok` (every joint read, no fault). HardwareError when a device does not
    answer the set-up."""
    hardware.configure()
    summary = ReadoutSummary()
    seen = np.zeros(hardware.n, dtype=bool)
    q = np.zeros(hardware.n)

    def take(reading: HardwareReading) -> None:
        summary.take_faults(reading)
        seen[reading.joints_fresh] = True
        q[:] = reading.q_rad
        summary.fresh_cycles += bool(reading.joints_fresh.all())

    def result() -> dict:
        return {"q_rad": {name: (float(q[i]) if seen[i] else None) for i, name in enumerate(hardware.names)},
                "cycles": summary.cycles, "fresh_cycles": summary.fresh_cycles, "errors": list(summary.errors),
                "ok": bool(seen.all()) and not summary.errors}

    def warm(reading: HardwareReading) -> bool:
        summary.take_faults(reading)
        seen[reading.joints_fresh] = True
        return bool(seen.all()) or bool(summary.errors)

    k, _ = warm_up(hardware, pacer, warm)
    if not seen.all() or summary.errors:
        return result()

    def on_reading(i: int, reading: HardwareReading) -> bool:
        take(reading)
        summary.cycles += 1
        if on_line is not None and summary.cycles % line_every == 0:
            on_line(result())
        return False

    _read_until_done(hardware, pacer, n_cycles, on_reading, k)
    return result()


def _read_until_done(hardware: RobotHardware, pacer, n_cycles: int | None, on_reading, start: int) -> None:
    """n_cycles of readings from cycle `start`; with n_cycles None, until Ctrl-C (which then ends it quietly)."""
    try:
        run_cycles(hardware, pacer, n_cycles, on_reading, start=start)
    except KeyboardInterrupt:
        if n_cycles is not None:
            raise


ZERO_SETTLE_CYCLES = 20
"""Cycles after ZERO before the wrench is read: samples taken before the zero may still be on their way."""


def read_jr3(hardware: RobotHardware, pacer, n_cycles: int | None, zero: bool = False, needs_pose: bool = False,
             on_line: Callable[[dict], None] | None = None, line_every: int = 100) -> dict:
    """Configure `hardware` (never activated), wait for the JR3's first sample (and, with a model for tool
    gravity (needs_pose), every joint's position), ZERO it when asked, then n_cycles (None: until KeyboardInterrupt) of
    readings. The result: `wrench` (fx_n .. mz_nm, the newest sample, sensor frame, tool gravity removed where
    the hardware has a model), `cycles`, `fresh_cycles` (a new JR3 sample), `errors`, `ok` (samples came, no
    fault). HardwareError when a device does not answer the set-up."""
    hardware.configure()
    summary = ReadoutSummary()
    need_joints = needs_pose and hardware.n > 0
    got_jr3 = [False]

    def result() -> dict:
        return {"wrench": wrench_dict(wrench) if got_jr3[0] else None, "cycles": summary.cycles,
                "fresh_cycles": summary.fresh_cycles, "errors": list(summary.errors),
                "ok": got_jr3[0] and summary.fresh_cycles > 0 and not summary.errors}

    wrench = np.zeros(6)
    joints_seen = np.zeros(hardware.n, dtype=bool)

    jr3_samples = [0]

    def warm(reading: HardwareReading) -> bool:
        summary.take_faults(reading)
        # two samples: the I/O board's first fresh one replays its set-up answer, which can predate the sensor's
        # first sample (a zero taken on it would take nothing off)
        jr3_samples[0] += reading.jr3_fresh
        got_jr3[0] = jr3_samples[0] >= 2
        joints_seen[reading.joints_fresh] = True
        return bool(summary.errors) or (got_jr3[0] and (not need_joints or bool(joints_seen.all())))

    k, _ = warm_up(hardware, pacer, warm)
    if summary.errors or not got_jr3[0] or (need_joints and not joints_seen.all()):
        if not summary.errors:
            missing = "a JR3 sample" if not got_jr3[0] else (
                f"positions of {[n for n, s in zip(hardware.names, joints_seen) if not s]} (tool gravity "
                "compensation needs the arm's pose; --raw reads without it)")
            summary.errors.append(f"no {missing} in {WARMUP_CYCLES} cycles")
        got_jr3[0] = False
        return result()
    if zero:
        hardware.zero_jr3()
        k = run_cycles(hardware, pacer, ZERO_SETTLE_CYCLES, lambda i, r: summary.take_faults(r), start=k)

    def on_reading(i: int, reading: HardwareReading) -> bool:
        summary.take_faults(reading)
        summary.cycles += 1
        if reading.jr3_fresh:
            summary.fresh_cycles += 1
            wrench[:] = reading.wrench_sensor
        if on_line is not None and summary.cycles % line_every == 0:
            on_line(result())
        return False

    _read_until_done(hardware, pacer, n_cycles, on_reading, k)
    return result()
