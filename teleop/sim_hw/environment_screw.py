"""A screw in a threaded hole: peg-in-hole at the head's slot, stiff axial contact, thread friction, bottoming.

Geometry (world frame, the hole's axis vertical through axis_xy_m): the screw head is a cylinder of radius
head_radius_m and height head_height_m whose top is at

    z_top = head_top_z0_m - pitch_m * turns

with a slot (recess) of radius slot_radius_m and depth slot_depth_m in its top. `turns` > 0 is tightening:
turning clockwise seen from above, i.e. about -z. The work piece is a plate at the height where the head lands
after max_turns (z_top - head_height_m at max_turns), so the head bottoms out on it.

Contacts (normal forces never pull; the laws are written out at the top of teleop/sim_hw/contact_models.c,
which computes this model: screw_wrench):
- Inserted: the tip within the slot radius and below z_top. The socket's wall (the peg in the hole) is a stiff
  lateral spring-damper that acts only beyond the wall radius: a chamfer narrows it from slot_radius_m at the
  top to the clearance at lead_in_m deep, so entering at the rim has no force step and the chamfer guides the
  tool onto the axis as it goes in. Pressing on the slot bottom (z_top - slot_depth_m) is a stiff axial contact.
- On the head outside the slot: the nearest of the head's top face and its side pushes the tip out.
- Elsewhere below the plate's surface: the plate pushes the tip up.

Coupling of the tool's rotation to the screw (only while inserted): at insertion the tool orientation is taken
as reference; phi is the tool's rotation about the axis since then (the twist about z of R R_ref^T, unwrapped
over turns). A torsional spring-damper between phi and the screw angle psi transmits
    tau = k_rot (phi - psi) + c_rot w_z        (the tool's torque on the screw, about +z)
The massless screw sticks while |tau| <= thread_torque_nm; beyond it psi slides along so that the spring carries
exactly +-thread_torque_nm (Coulomb thread friction), and the screw advances pitch_m per turn of psi. At
max_turns the screw bottoms out: tightening no longer slides, the spring then stands against a fixed screw (the
stiff rotational stop) and the head stays put (the axial stop). Loosening below turns = 0 is not stopped.
The environment's moment on the tool is -tau about z (about the tip, which the slot holds on the axis); tilt
about the other axes is not constrained (the tip is a point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from teleop.controllers.scalars import floats
from teleop.schema import spec, validate_instance
from teleop.sim_hw.environment_compiled import CompiledEnvironment


@dataclass(frozen=True, kw_only=True)
class ScrewParams:
    axis_xy_m: tuple[float, float] = spec((0.63, 0.0), doc="x, y of the hole's vertical axis [m]")
    head_top_z0_m: float = spec(0.44, doc="height of the head's top at turns = 0 [m]")
    head_radius_m: float = spec(0.005, gt=0)
    head_height_m: float = spec(0.0035, gt=0)
    slot_radius_m: float = spec(0.0025, gt=0, doc="the tip within this radius is inside the slot")
    slot_depth_m: float = spec(0.002, gt=0)
    lead_in_m: float = spec(0.001, gt=0, doc="depth of the socket's chamfer, from slot_radius_m to clearance_m")
    clearance_m: float = spec(0.0002, ge=0, doc="play of the tool in the socket (tip point off the axis)")
    pitch_m: float = spec(0.0008, gt=0, doc="axial advance per turn (M5: 0.8 mm)")
    max_turns: float = spec(5.0, gt=0, doc="turns at which the head bottoms out on the plate")
    initial_turns: float = spec(0.0, ge=0, doc="turns already driven at the start")
    thread_torque_nm: float = spec(0.15, gt=0, doc="Coulomb friction torque of the thread")
    plate: bool = spec(True, doc="model the work piece's surface around the head")
    axial_stiffness_n_per_m: float = spec(5.0e4, gt=0)
    axial_damping_n_s_per_m: float = spec(30.0, ge=0)
    lateral_stiffness_n_per_m: float = spec(5.0e4, gt=0, doc="the hole's constraint toward the axis")
    lateral_damping_n_s_per_m: float = spec(30.0, ge=0)
    torsional_stiffness_nm_per_rad: float = spec(50.0, gt=0, doc="tool-slot coupling")
    torsional_damping_nm_s_per_rad: float = spec(0.1, ge=0)

    def __post_init__(self):
        validate_instance(self)
        if not self.slot_radius_m < self.head_radius_m:
            raise ValueError(
                f"slot_radius_m = {self.slot_radius_m!r}: must be below head_radius_m = {self.head_radius_m!r}"
            )
        if not self.slot_depth_m < self.head_height_m:
            raise ValueError(
                f"slot_depth_m = {self.slot_depth_m!r}: must be below head_height_m = {self.head_height_m!r}"
            )
        if not self.clearance_m < self.slot_radius_m:
            raise ValueError(f"clearance_m = {self.clearance_m!r}: must be below slot_radius_m = {self.slot_radius_m!r}")
        if not self.lead_in_m <= self.slot_depth_m:
            raise ValueError(f"lead_in_m = {self.lead_in_m!r}: must be at most slot_depth_m = {self.slot_depth_m!r}")
        if not self.initial_turns <= self.max_turns:
            raise ValueError(f"initial_turns = {self.initial_turns!r}: must be at most max_turns = {self.max_turns!r}")


_STATE_SLOTS = ("turns", "engaged", "ref0", "ref1", "ref2", "ref3", "ref4", "ref5", "twist_raw", "phi", "psi",
                "turns_at_insertion")


class Screw(CompiledEnvironment):
    name = "screw"
    kind = "screw"

    def __init__(self, params: ScrewParams | None = None):
        self.params = p = params or ScrewParams()
        self._axx, self._axy = p.axis_xy_m
        self._head_r = p.head_radius_m
        self._plate_z = p.head_top_z0_m - p.pitch_m * p.max_turns - p.head_height_m if p.plate else -math.inf
        super().__init__({
            "axis_x": self._axx, "axis_y": self._axy, "z0": p.head_top_z0_m, "pitch": p.pitch_m,
            "head_r": p.head_radius_m, "head_r2": p.head_radius_m**2, "head_h": p.head_height_m,
            "slot_r2": p.slot_radius_m**2, "slot_r": p.slot_radius_m, "clearance": p.clearance_m,
            "slot_d": p.slot_depth_m, "lead_in": p.lead_in_m, "max_turns": p.max_turns,
            "thread_torque": p.thread_torque_nm, "plate_z": self._plate_z,
            "k_ax": p.axial_stiffness_n_per_m, "c_ax": p.axial_damping_n_s_per_m,
            "k_lat": p.lateral_stiffness_n_per_m, "c_lat": p.lateral_damping_n_s_per_m,
            "k_rot": p.torsional_stiffness_nm_per_rad, "c_rot": p.torsional_damping_nm_s_per_rad,
        })
        self.reset()

    def _state_slots(self) -> tuple[str, ...]:
        return _STATE_SLOTS

    def reset(self) -> None:
        super().reset()
        for slot in _STATE_SLOTS:
            self._set(slot, 0.0)
        self.turns = float(self.params.initial_turns)

    @property
    def turns(self) -> float:
        """Screw turns driven, > 0 tightening."""
        return self._get("turns")

    @turns.setter
    def turns(self, value: float) -> None:
        self._set("turns", float(value))

    @property
    def engaged(self) -> bool:
        """The tip is inside the slot and the tool's rotation coupled to the screw."""
        return bool(self._get("engaged"))

    @property
    def head_top_z(self) -> float:
        """Height of the head's top now [m]."""
        return self.params.head_top_z0_m - self.params.pitch_m * self.turns

    @property
    def plate_z(self) -> float:
        """Height of the plate's surface [m] (-inf without plate)."""
        return self._plate_z

    @property
    def coupling_torque_nm(self) -> float:
        """Deflection torque of the tool-slot spring, k_rot (phi - psi), about +z [N m] (0 unless engaged)."""
        if not self.engaged:
            return 0.0
        return self.params.torsional_stiffness_nm_per_rad * (self._get("phi") - self._get("psi"))

    def clearance_m(self, p) -> float:
        """A lower bound [m] of the distance from p to the screw and the plate: the distance to the head's
        cylinder extended downwards (the slot and the head lie in it) or to the plate, the nearer."""
        px, py, pz = floats(p)
        dx, dy = px - self._axx, py - self._axy
        e_r = max(math.sqrt(dx * dx + dy * dy) - self._head_r, 0.0)
        e_z = max(pz - self.head_top_z, 0.0)
        return min(math.sqrt(e_r * e_r + e_z * e_z), max(pz - self._plate_z, 0.0))

    def leave(self) -> None:
        self.in_contact = False
        self._set("engaged", 0.0)  # the tool's orientation is taken afresh at the next insertion
