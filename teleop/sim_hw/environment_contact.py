"""The two laws every contact shares: a normal force that never pulls, and spring-slider Coulomb friction.

Normal force at penetration depth d >= 0 [m] growing at d' [m/s] (d' > 0 going in):

    f_n = max(0, k d + (c_kv + c_hc d) d')

k [N/m] the stiffness, c_kv [N s/m] Kelvin-Voigt damping, c_hc [N s/m^2] Hunt-Crossley damping (damping that
grows with depth, so the force starts from zero at impact). Either damping may be zero. The clamp is what keeps
a contact from pulling the tool back when it leaves the surface faster than the spring relaxes.

Tangential friction is a spring-slider: while the tip sticks, an anchor on the surface holds it with a
tangential spring k_t and damper c_t; when that force would exceed mu f_n the anchor slides along so the force
stays mu f_n (Coulomb). Unlike a velocity-regularised Coulomb law it sticks truly at rest and has no
velocity threshold, and its stiffness is bounded, so it is as stable at the plant's rate as the normal contact.
"""

from __future__ import annotations

import math


def normal_force(depth: float, depth_rate: float, stiffness: float, damping_kv: float, damping_hc: float) -> float:
    """max(0, k d + (c_kv + c_hc d) d') [N]; depth [m] >= 0, depth_rate [m/s], positive going in."""
    f = stiffness * depth + (damping_kv + damping_hc * depth) * depth_rate
    return f if f > 0.0 else 0.0  # the clamp: a contact never pulls (a conditional is cheaper than max())


class StickSlipFriction:
    """Coulomb friction on a surface with unit normal n, by an anchor that sticks or slides.

    mu (-), tangential_stiffness [N/m], tangential_damping [N s/m]. Call `force` every sub-step while in contact
    and `release` when the contact ends (the anchor is set again at the next touch).
    """

    __slots__ = ("_anchor", "c", "k", "mu")

    def __init__(self, mu: float, tangential_stiffness: float, tangential_damping: float):
        self.mu = mu
        self.k = tangential_stiffness
        self.c = tangential_damping
        self._anchor = None

    def release(self) -> None:
        self._anchor = None

    def force(self, px, py, pz, vx, vy, vz, nx, ny, nz, fn) -> tuple[float, float, float]:
        """Friction force (3,) [N] on the tip at p [m] moving at v [m/s], normal n (unit), normal force fn [N]."""
        if self._anchor is None:
            self._anchor = (px, py, pz)
            return 0.0, 0.0, 0.0
        ax, ay, az = self._anchor
        sx, sy, sz = px - ax, py - ay, pz - az
        sn = sx * nx + sy * ny + sz * nz
        sx, sy, sz = sx - sn * nx, sy - sn * ny, sz - sn * nz  # tangential stretch of the spring
        vn = vx * nx + vy * ny + vz * nz
        k, c = self.k, self.c
        fx = -(k * sx + c * (vx - vn * nx))
        fy = -(k * sy + c * (vy - vn * ny))
        fz = -(k * sz + c * (vz - vn * nz))
        limit = self.mu * fn
        f2 = fx * fx + fy * fy + fz * fz
        if f2 > limit * limit:
            # slide: scale to the Coulomb limit and move the anchor so the spring alone carries it
            scale = limit / math.sqrt(f2)
            fx, fy, fz = fx * scale, fy * scale, fz * scale
            self._anchor = (px + fx / k, py + fy / k, pz + fz / k)
        return fx, fy, fz
