"""Checks of a URDF against physics and against its config, run once at load (pure: text and arrays in).

- Every link's <inertial> must be physically possible: mass >= 0, and with mass the rotational inertia about
  the centre of mass must be positive definite and satisfy the triangle inequality of its principal moments
  (I1 + I2 >= I3 for each ordering; a rigid body's moments can never violate it). Pinocchio accepts any
  numbers; a negative mass makes ABA and the compensation terms silently wrong.
- The config's joint limits must lie within the URDF's (position range, velocity, effort); where they are
  narrower the config's are used, and a warning says so.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from teleop.controllers.robot_spec import JointSpec
from teleop.errors import ModelError

# relative tolerance of the positivity and triangle checks (URDFs print 4-6 significant digits)
INERTIA_RELATIVE_TOLERANCE = 1e-6
# a config limit may exceed the URDF's by this much (rounding in either file) before it is refused
LIMIT_TOLERANCE = 1e-9


def inertia_problem(mass_kg: float, inertia: np.ndarray) -> str | None:
    """Why (mass, 3x3 inertia about the CoM) is not a rigid body, or None if it is one."""
    if not math.isfinite(mass_kg) or mass_kg < 0.0:
        return f"mass = {mass_kg:g} kg (must be >= 0)"
    if not np.all(np.isfinite(inertia)):
        return "inertia has a non-finite entry"
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12):
        return "inertia is not symmetric"
    moments = np.linalg.eigvalsh(inertia)  # ascending
    scale = max(float(np.max(np.abs(moments))), 1e-300)
    tol = INERTIA_RELATIVE_TOLERANCE * scale
    if mass_kg == 0.0:
        return None if scale <= 1e-12 else "inertia without mass (mass = 0 kg)"
    if moments[0] <= tol:
        return (f"inertia is not positive definite (principal moments {moments[0]:.6g}, {moments[1]:.6g}, "
                f"{moments[2]:.6g} kg m^2)")
    if moments[0] + moments[1] < moments[2] - tol:
        return (f"principal moments {moments[0]:.6g} + {moments[1]:.6g} < {moments[2]:.6g} kg m^2 violate the "
                "triangle inequality (no rigid body has them)")
    return None


def check_link_inertias(urdf_xml: str, source: str) -> None:
    """ModelError naming the first link of the URDF text whose <inertial> is physically impossible."""
    try:
        root = ET.fromstring(urdf_xml)
    except ET.ParseError as exc:
        raise ModelError(f"{source}: cannot be parsed as URDF: {exc}") from None
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
        try:
            mass = float(mass_el.get("value")) if mass_el is not None else 0.0
            a = {k: float(inertia_el.get(k, "0")) if inertia_el is not None else 0.0
                 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{source}: link {link.get('name')!r}: <inertial> has a non-numeric value: {exc}") from None
        inertia = np.array([[a["ixx"], a["ixy"], a["ixz"]], [a["ixy"], a["iyy"], a["iyz"]],
                            [a["ixz"], a["iyz"], a["izz"]]])
        why = inertia_problem(mass, inertia)
        if why is not None:
            raise ModelError(f"{source}: link {link.get('name')!r} is physically impossible: {why}")


def compare_joint_limits(joints: tuple[JointSpec, ...], lower: np.ndarray, upper: np.ndarray,
                         velocity: np.ndarray, effort: np.ndarray, source: str) -> list[str]:
    """Warnings where the config is narrower than the URDF (the config's limits are used); ModelError where a
    config limit lies outside the URDF's. URDF entries that are not finite and positive are not compared."""
    warnings = []
    for i, j in enumerate(joints):
        lo, hi = float(lower[i]), float(upper[i])
        if math.isfinite(lo) and math.isfinite(hi) and lo < hi:
            if j.position_min_rad < lo - LIMIT_TOLERANCE or j.position_max_rad > hi + LIMIT_TOLERANCE:
                raise ModelError(
                    f"{source}: joint {j.name}: config position limits [{j.position_min_rad:g}, "
                    f"{j.position_max_rad:g}] rad lie outside the URDF's [{lo:g}, {hi:g}]; allowed within them")
            if j.position_min_rad > lo + LIMIT_TOLERANCE or j.position_max_rad < hi - LIMIT_TOLERANCE:
                warnings.append(f"joint {j.name}: config position limits [{j.position_min_rad:g}, "
                                f"{j.position_max_rad:g}] rad are narrower than the URDF's [{lo:g}, {hi:g}]; "
                                "the config's are used")
        for key, value, urdf_value, unit in (("velocity_limit_rad_s", j.velocity_limit_rad_s, velocity[i], "rad/s"),
                                             ("torque_limit_nm", j.torque_limit_nm, effort[i], "N m")):
            u = float(urdf_value)
            if not (math.isfinite(u) and u > 0.0):
                continue
            if value > u * (1.0 + LIMIT_TOLERANCE):
                raise ModelError(f"{source}: joint {j.name}: config {key} = {value:g} {unit} exceeds the URDF's "
                                 f"limit {u:g}; allowed <= {u:g}")
            if value < u * (1.0 - LIMIT_TOLERANCE):
                warnings.append(f"joint {j.name}: config {key} = {value:g} {unit} is below the URDF's {u:g}; "
                                "the config's is used")
    return warnings
