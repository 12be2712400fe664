"""The camera head as `teleop sim-hw slave` serves it: the simulated head (camera_head_sim.py) on the hardware
file's camera-head bus, with the side's injected faults that name one of its drives (hardware.faults:
amplifier_fault -> the drive goes to FAULT with an EMCY, heartbeat_loss -> it stops its heartbeat), at rest at
the zero pose until a host drives it. step(t_ns) after each step of the arm's plant.
"""

from __future__ import annotations

from teleop.drivers import cia402_codec as co
from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.sim_hw.camera_head_sim import CameraHeadSim
from teleop.sim_hw.fault_schedule import FaultSchedule


MAX_CATCH_UP = 50


class ServedCameraHead:
    def __init__(self, cfg: CameraHeadConfig, period_ns: int, faults: FaultSchedule):
        self.sim = CameraHeadSim(cfg, period_ns)
        self.names = cfg.drive_names()
        self.faults = faults
        self._period_ns = period_ns
        self._t0_ns: int | None = None
        self._t_ns = 0
        self._faulted: set[str] = set()

    def step(self, t_ns: int) -> None:
        """The head's plant up to t_ns in whole periods (a late loop catches up, as the arm's plant does, so the
        simulated head never falls behind the wall clock; at most MAX_CATCH_UP periods at once)."""
        if self._t0_ns is None:
            self._t0_ns = self._t_ns = t_ns - self._period_ns
        n = (t_ns - self._t_ns) // self._period_ns
        if n > MAX_CATCH_UP:
            self._t_ns += (n - MAX_CATCH_UP) * self._period_ns
            n = MAX_CATCH_UP
        for _ in range(n):
            self._t_ns += self._period_ns
            self._step(self._t_ns)

    def _step(self, t_ns: int) -> None:
        f = self.faults
        if f:
            t_s = (t_ns - self._t0_ns) * 1e-9
            for name, drive in zip(self.names, self.sim.drives):
                if name not in self._faulted and f.active("amplifier_fault", t_s, name) is not None:
                    self._faulted.add(name)
                    drive.fault(co.EMCY_DEVICE_HARDWARE, co.ERR_REG_GENERIC)
                drive.heartbeat_silenced = f.active("heartbeat_loss", t_s, name) is not None
        self.sim.step(t_ns)

    def close(self) -> None:
        self.sim.close()
