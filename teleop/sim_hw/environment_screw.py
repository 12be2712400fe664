"""A screw in a threaded hole: peg-in-hole at the head's slot, stiff axial contact, thread friction, bottoming.

Geometry (world frame, the hole's axis vertical through axis_xy_m): the screw head is a cylinder of radius
head_radius_m and height head_height_m whose top is at

    z_top = head_top_z0_m - pitch_m * turns

with a slot (recess) of radius slot_radius_m and depth slot_depth_m in its top. `turns` > 0 is tightening:
turning clockwise seen from above, i.e. about -z. The work piece is a plate at the height where the head lands
after max_turns (z_top - head_height_m at max_turns), so the head bottoms out on it.

Contacts (normal forces never pull; teleop.sim_hw.environment_contact):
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

import numpy as np

from teleop.schema import spec, validate_instance
from teleop.controllers.scalars import floats
from teleop.sim_hw.environment_base import Environment
from teleop.sim_hw.environment_contact import normal_force

_TWO_PI = 2.0 * math.pi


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


class Screw(Environment):
    name = "screw"

    def __init__(self, params: ScrewParams | None = None):
        super().__init__()
        self.params = p = params or ScrewParams()
        self._axx, self._axy = p.axis_xy_m
        self._z0 = p.head_top_z0_m
        self._pitch = p.pitch_m
        self._head_r = p.head_radius_m
        self._head_r2 = p.head_radius_m**2
        self._head_h = p.head_height_m
        self._slot_r2 = p.slot_radius_m**2
        self._slot_r = p.slot_radius_m
        self._clearance = p.clearance_m
        self._slot_d = p.slot_depth_m
        self._lead_in = p.lead_in_m
        self._max_turns = p.max_turns
        self._tau_f = p.thread_torque_nm
        self._plate_z = p.head_top_z0_m - p.pitch_m * p.max_turns - p.head_height_m if p.plate else -math.inf
        self._k_ax, self._c_ax = p.axial_stiffness_n_per_m, p.axial_damping_n_s_per_m
        self._k_lat, self._c_lat = p.lateral_stiffness_n_per_m, p.lateral_damping_n_s_per_m
        self._k_rot, self._c_rot = p.torsional_stiffness_nm_per_rad, p.torsional_damping_nm_s_per_rad
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.turns = float(self.params.initial_turns)  # screw turns driven, > 0 tightening
        self.engaged = False  # the tip inside the slot, the rotation coupled
        self._ref = None  # rows 0 and 1 of R_world_tool at insertion
        self._twist_raw = 0.0
        self._phi = 0.0  # tool rotation about +z since insertion [rad]
        self._psi = 0.0  # screw rotation about +z since insertion [rad]
        self._turns_at_insertion = self.turns

    @property
    def head_top_z(self) -> float:
        """Height of the head's top now [m]."""
        return self._z0 - self._pitch * self.turns

    @property
    def plate_z(self) -> float:
        """Height of the plate's surface [m] (-inf without plate)."""
        return self._plate_z

    @property
    def coupling_torque_nm(self) -> float:
        """Deflection torque of the tool-slot spring, k_rot (phi - psi), about +z [N m] (0 unless engaged)."""
        return self._k_rot * (self._phi - self._psi) if self.engaged else 0.0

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
        self.engaged = False

    def wrench_on_tool(self, p, R, v, w, dt):
        px, py, pz = floats(p)
        vx, vy, vz = floats(v)
        dx, dy = px - self._axx, py - self._axy
        r2 = dx * dx + dy * dy
        z_top = self._z0 - self._pitch * self.turns
        fx = fy = fz = mz = 0.0
        if pz < z_top and r2 < self._slot_r2:
            self.in_contact = True
            insertion = z_top - pz
            ramp = insertion / self._lead_in if insertion < self._lead_in else 1.0
            wall = self._slot_r - ramp * (self._slot_r - self._clearance)
            r = math.sqrt(r2)
            if r > wall:  # against the socket's wall: pushed back toward the axis
                nx, ny = dx / r, dy / r
                fn = normal_force(r - wall, vx * nx + vy * ny, self._k_lat, self._c_lat, 0.0)
                fx, fy = -fn * nx, -fn * ny
            depth = insertion - self._slot_d
            if depth > 0.0:
                fz = normal_force(depth, -vz, self._k_ax, self._c_ax, 0.0)
            mz = self._twist_reaction(R, floats(w)[2])
            return np.array((fx, fy, fz, 0.0, 0.0, mz))
        self.engaged = False
        if r2 < self._head_r2 and z_top - self._head_h < pz < z_top:
            self.in_contact = True
            depth_top = z_top - pz
            r = math.sqrt(r2)
            depth_side = self._head_r - r
            if depth_top <= depth_side:
                fz = normal_force(depth_top, -vz, self._k_ax, self._c_ax, 0.0)
            else:
                nx, ny = dx / r, dy / r
                fn = normal_force(depth_side, -(vx * nx + vy * ny), self._k_ax, self._c_ax, 0.0)
                fx, fy = fn * nx, fn * ny
        elif pz < self._plate_z:
            self.in_contact = True
            fz = normal_force(self._plate_z - pz, -vz, self._k_ax, self._c_ax, 0.0)
        else:
            self.leave()
            return np.zeros(6)
        return np.array((fx, fy, fz, 0.0, 0.0, 0.0))

    def _twist_reaction(self, R, wz: float) -> float:
        """Advance the tool-slot spring and the thread; the environment's moment on the tool about z [N m]."""
        (r00, r01, r02), (r10, r11, r12), _ = floats(R)
        if not self.engaged:
            self.engaged = True
            self._ref = (r00, r01, r02, r10, r11, r12)
            self._twist_raw = self._phi = self._psi = 0.0
            self._turns_at_insertion = self.turns
        a00, a01, a02, a10, a11, a12 = self._ref
        # twist about z of R R_ref^T: atan2(m10 - m01, m00 + m11) = 2 atan2(q_z, q_w) of that rotation
        raw = math.atan2(
            (r10 * a00 + r11 * a01 + r12 * a02) - (r00 * a10 + r01 * a11 + r02 * a12),
            (r00 * a00 + r01 * a01 + r02 * a02) + (r10 * a10 + r11 * a11 + r12 * a12),
        )
        d = raw - self._twist_raw
        if d > math.pi:
            d -= _TWO_PI
        elif d < -math.pi:
            d += _TWO_PI
        self._twist_raw = raw
        phi = self._phi + d
        self._phi = phi
        k = self._k_rot
        tau = k * (phi - self._psi) + self._c_rot * wz
        tau_f = self._tau_f
        if tau > tau_f or tau < -tau_f:
            limited = tau_f if tau > 0.0 else -tau_f
            psi = phi - limited / k
            turns = self._turns_at_insertion - psi / _TWO_PI
            if turns > self._max_turns:
                # bottomed out: the screw stops, the spring stands against it
                turns = self._max_turns
                psi = (self._turns_at_insertion - turns) * _TWO_PI
                tau = k * (phi - psi) + self._c_rot * wz
            else:
                tau = limited
            self._psi = psi
            self.turns = turns
        return -tau
