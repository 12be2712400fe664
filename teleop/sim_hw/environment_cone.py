"""An aluminium cone, apex up: stiff, lightly damped, touched on its lateral surface.

The cone's axis is vertical through apex_m; its lateral surface makes half_angle_rad with the axis and reaches
height_m below the apex (its base rests on a support). In the half-plane through the axis and the tip, at radial
distance r and height z_rel = z - z_apex, the signed distance to the lateral surface is

    s = r cos(a) + z_rel sin(a)          (a = half angle; s < 0 inside)

and the closest surface point lies along the outward normal n = (cos(a) e_r, sin(a)), e_r the radial unit
vector: the depth is -s and the normal force acts along n, with optional spring-slider Coulomb friction along
the surface (teleop/sim_hw/contact_models.c: cone_surface). On the axis itself e_r is undefined and +x is
taken.
The contact is a point: no moment about the tip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from teleop.controllers.scalars import floats
from teleop.schema import spec, validate_instance
from teleop.sim_hw.environment_surface import SurfaceContact

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class ConeParams:
    apex_m: Vec3 = spec((0.63, 0.0, 0.44), doc="apex, world frame [m]")
    half_angle_rad: float = spec(0.5236, gt=0.05, lt=1.5, doc="angle between axis and surface (30 deg)")
    height_m: float = spec(0.10, gt=0, doc="apex to base")
    stiffness_n_per_m: float = spec(5.0e4, gt=0, doc="effectively rigid aluminium: 1e4-1e5 N/m")
    damping_n_s_per_m: float = spec(30.0, ge=0, doc="light Kelvin-Voigt damping")
    hunt_crossley_damping_n_s_per_m2: float = spec(0.0, ge=0, doc="Hunt-Crossley damping, times the depth")
    friction_coefficient: float = spec(0.0, ge=0, le=2, doc="Coulomb mu along the surface; 0 = frictionless")
    tangential_stiffness_n_per_m: float = spec(5.0e4, gt=0, doc="stiffness of the sticking friction spring")
    tangential_damping_n_s_per_m: float = spec(30.0, ge=0)

    def __post_init__(self):
        validate_instance(self)


class Cone(SurfaceContact):
    name = "cone"
    kind = "cone"

    def __init__(self, params: ConeParams | None = None):
        self.params = p = params or ConeParams()
        self._ax, self._ay, self._az = p.apex_m
        self._h = p.height_m
        self._cos = math.cos(p.half_angle_rad)
        self._sin = math.sin(p.half_angle_rad)
        super().__init__(p, {"apex_x": self._ax, "apex_y": self._ay, "apex_z": self._az, "height": self._h,
                             "cos_half": self._cos, "sin_half": self._sin})

    def clearance_m(self, p) -> float:
        """A lower bound [m] of the distance from p to the cone: the largest gap to the three planes that
        support it (the tangent plane along the generator in p's half-plane, the apex's horizontal plane, the
        base's), all of which have the whole (convex) cone on one side."""
        px, py, pz = floats(p)
        dx, dy, z_rel = px - self._ax, py - self._ay, pz - self._az
        s = math.sqrt(dx * dx + dy * dy) * self._cos + z_rel * self._sin
        return max(s, z_rel, -self._h - z_rel, 0.0)
