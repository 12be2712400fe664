"""A solid touched at a point through its nearest surface: the part that the sponge and the cone share.

A subclass gives the geometry (its slots of teleop/sim_hw/contact_models.c: the depth of a tip inside the body
and the outward unit normal of the surface that pushes it out, computed there) and the common parameters
(stiffness, Kelvin-Voigt and Hunt-Crossley damping, optional spring-slider Coulomb friction); the normal force
acts along the normal and never pulls (the laws are written out at the top of contact_models.c). No moment
about the tip.
"""

from __future__ import annotations

from teleop.sim_hw.environment_compiled import CompiledEnvironment

_ANCHOR_SLOTS = ("has_anchor", "anchor_x", "anchor_y", "anchor_z")


class SurfaceContact(CompiledEnvironment):
    def __init__(self, params, geometry: dict[str, float]):
        friction = params.friction_coefficient > 0.0
        super().__init__({
            "stiffness": params.stiffness_n_per_m,
            "damping": params.damping_n_s_per_m,
            "damping_hc": params.hunt_crossley_damping_n_s_per_m2,
            "mu": params.friction_coefficient,  # 0 = frictionless
            "tangential_stiffness": params.tangential_stiffness_n_per_m if friction else 1.0,
            "tangential_damping": params.tangential_damping_n_s_per_m if friction else 0.0,
            **geometry,
        })

    def _state_slots(self) -> tuple[str, ...]:
        return _ANCHOR_SLOTS

    @property
    def friction_anchor(self) -> tuple[float, float, float] | None:
        """Where the friction spring is anchored on the surface [m], world frame (None: not in contact, or
        frictionless)."""
        if not self._get("has_anchor"):
            return None
        return self._get("anchor_x"), self._get("anchor_y"), self._get("anchor_z")

    def leave(self) -> None:
        self.in_contact = False
        self._set("has_anchor", 0.0)  # the anchor is set again at the next touch
