"""A solid touched at a point through its nearest surface: the part that the sponge and the cone share.

A subclass gives the geometry, `_surface(px, py, pz) -> (depth, nx, ny, nz) | None` (the depth [m] of a tip
inside the body and the outward unit normal of the surface that pushes it out), and the common parameters
(stiffness, Kelvin-Voigt and Hunt-Crossley damping, optional spring-slider Coulomb friction); the normal force of
teleop.sim_hw.environment_contact acts along the normal and never pulls. No moment about the tip.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from teleop.controllers.scalars import floats
from teleop.sim_hw.environment_base import Environment
from teleop.sim_hw.environment_contact import StickSlipFriction, normal_force


class SurfaceContact(Environment):
    def __init__(self, params):
        super().__init__()
        self._k = params.stiffness_n_per_m
        self._c = params.damping_n_s_per_m
        self._c_hc = params.hunt_crossley_damping_n_s_per_m2
        self._friction = None
        if params.friction_coefficient > 0.0:
            self._friction = StickSlipFriction(
                params.friction_coefficient, params.tangential_stiffness_n_per_m, params.tangential_damping_n_s_per_m
            )

    @abstractmethod
    def _surface(self, px: float, py: float, pz: float):
        """(depth [m], nx, ny, nz) of a tip at (px, py, pz) inside the body, or None outside it."""

    def leave(self) -> None:
        self.in_contact = False
        if self._friction is not None:
            self._friction.release()

    def contact_normal(self, p: np.ndarray) -> tuple[float, np.ndarray] | None:
        """(depth [m], outward unit normal (3,)) of the surface that pushes a tip at p (3,), or None outside."""
        hit = self._surface(*floats(p))
        return None if hit is None else (hit[0], np.array(hit[1:]))

    def wrench_on_tool(self, p, R, v, w, dt):
        px, py, pz = floats(p)
        hit = self._surface(px, py, pz)
        if hit is None:
            if self.in_contact:
                self.leave()
            return np.zeros(6)
        self.in_contact = True
        depth, nx, ny, nz = hit
        vx, vy, vz = floats(v)
        fn = normal_force(depth, -(vx * nx + vy * ny + vz * nz), self._k, self._c, self._c_hc)
        fx, fy, fz = fn * nx, fn * ny, fn * nz
        if self._friction is not None:
            tx, ty, tz = self._friction.force(px, py, pz, vx, vy, vz, nx, ny, nz, fn)
            fx, fy, fz = fx + tx, fy + ty, fz + tz
        return np.array((fx, fy, fz, 0.0, 0.0, 0.0))
