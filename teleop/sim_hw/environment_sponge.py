"""A soft sponge: a box-shaped block on a support, touched on its top and its four sides.

The block spans top_center_m +- size/2 in x and y and size_z below the top. A tip inside the block is pushed out
through the nearest of its top and side faces (its bottom rests on the support), with the normal force along
that face's outward normal and, if friction_coefficient > 0, spring-slider Coulomb friction along the face
(teleop/sim_hw/contact_models.c: sponge_surface). The contact is a point: no moment about the tip.
The default block sits 4 cm below the slave's home tool tip (0.63, 0, 0.48) [m], slave base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from teleop.controllers.scalars import floats
from teleop.schema import spec, validate_instance
from teleop.sim_hw.environment_surface import SurfaceContact

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class SpongeParams:
    top_center_m: Vec3 = spec((0.63, 0.0, 0.44), doc="centre of the top face, world frame [m]")
    size_m: Vec3 = spec((0.20, 0.20, 0.10), gt=0, doc="extent in x, y and height [m]")
    stiffness_n_per_m: float = spec(500.0, gt=0, doc="normal stiffness (soft foam: 1e2-1e3 N/m)")
    damping_n_s_per_m: float = spec(5.0, ge=0, doc="Kelvin-Voigt damping")
    hunt_crossley_damping_n_s_per_m2: float = spec(0.0, ge=0, doc="Hunt-Crossley damping, times the depth")
    friction_coefficient: float = spec(0.0, ge=0, le=2, doc="Coulomb mu along the surface; 0 = frictionless")
    tangential_stiffness_n_per_m: float = spec(500.0, gt=0, doc="stiffness of the sticking friction spring")
    tangential_damping_n_s_per_m: float = spec(5.0, ge=0)

    def __post_init__(self):
        validate_instance(self)


class Sponge(SurfaceContact):
    name = "sponge"
    kind = "sponge"

    def __init__(self, params: SpongeParams | None = None):
        self.params = p = params or SpongeParams()
        self._cx, self._cy, self._top = p.top_center_m
        self._hx, self._hy = 0.5 * p.size_m[0], 0.5 * p.size_m[1]
        self._bottom = self._top - p.size_m[2]
        super().__init__(p, {"center_x": self._cx, "center_y": self._cy, "top": self._top, "half_x": self._hx,
                             "half_y": self._hy, "bottom": self._bottom})

    def clearance_m(self, p) -> float:
        """Distance [m] from p to the block (0 inside)."""
        px, py, pz = floats(p)
        ex = abs(px - self._cx) - self._hx
        ey = abs(py - self._cy) - self._hy
        ez = max(pz - self._top, self._bottom - pz)
        ex, ey, ez = max(ex, 0.0), max(ey, 0.0), max(ez, 0.0)
        return math.sqrt(ex * ex + ey * ey + ez * ez)
