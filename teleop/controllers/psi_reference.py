"""The slave's swivel target when psi is commanded: a smooth approach to the master's psi, never a jump.

The commanded psi arrives as the link delivers it: a staircase at the tracker's rate, steps where packets were
lost, and at engage an offset from the arm's own psi of any size. Configuration control turns every step of its
target into a step of q_d, and the stiffness law's feedforward M(q) q_d'' into a torque pulse. So the target
x follows the command u through a critically damped second-order filter with its velocity and acceleration
bounded (semi-implicit Euler, wrapped angles):

    a = clip(wn^2 wrap(u - x) - 2 wn v, +-a_max),   v <- clip(v + a dt, +-v_max),   x <- wrap(x + v dt)

wn = 2 pi bandwidth_hz. A ramp of the command at rate w is followed with a lag of 2 w / wn; a step is approached
at no more than v_max, its velocity changing by at most a_max dt per cycle. Pure and real-time safe.
"""

from __future__ import annotations

import math

from teleop.controllers.swivel import wrap_angle


class PsiReference:
    """x [rad], v [rad/s]: the swivel target configuration control is given while psi is commanded."""

    def __init__(self, bandwidth_hz: float, max_rate_rad_s: float, max_acceleration_rad_s2: float, dt_s: float):
        for key, value in (("bandwidth_hz", bandwidth_hz), ("max_rate_rad_s", max_rate_rad_s),
                           ("max_acceleration_rad_s2", max_acceleration_rad_s2), ("dt_s", dt_s)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{key} = {value!r}: allowed a finite number > 0")
        wn = 2.0 * math.pi * bandwidth_hz
        if wn * dt_s > 0.5:
            raise ValueError(f"bandwidth_hz = {bandwidth_hz!r}: allowed <= {0.5 / (2 * math.pi * dt_s):.0f} Hz at "
                             f"a period of {dt_s} s (the discrete filter is accurate well below its sample rate)")
        self._wn2 = wn * wn
        self._2wn = 2.0 * wn
        self._v_max = float(max_rate_rad_s)
        self._a_step = float(max_acceleration_rad_s2) * dt_s
        self._dt = float(dt_s)
        self.x = 0.0
        self.v = 0.0

    def reset(self, psi_rad: float) -> None:
        """Start at psi_rad at rest (at engage: the arm's own psi)."""
        self.x = wrap_angle(float(psi_rad))
        self.v = 0.0

    def step(self, psi_command_rad: float) -> float:
        """The target after one period toward psi_command_rad [rad]."""
        dv = (self._wn2 * wrap_angle(psi_command_rad - self.x) - self._2wn * self.v) * self._dt
        a_step = self._a_step
        v = self.v + (a_step if dv > a_step else -a_step if dv < -a_step else dv)
        v_max = self._v_max
        self.v = v = v_max if v > v_max else -v_max if v < -v_max else v
        self.x = wrap_angle(self.x + v * self._dt)
        return self.x
