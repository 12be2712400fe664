"""The operator's arm above the hand: a fixed shoulder, the wrist at the hand, an elbow with a scripted swivel.

The hand (operator.py) holds the handle; the wrist W is the handle point. With the shoulder S fixed and the
segment lengths l_u (upper arm) and l_f (forearm), the elbow lies on the circle the two lengths allow about the
line S-W: centre S + c u, radius r, u = (W - S) / |W - S|,

    c = (l_u^2 - l_f^2 + |W - S|^2) / (2 |W - S|),     r = sqrt(l_u^2 - c^2)

(|W - S| clamped to the reachable band [|l_u - l_f|, l_u + l_f], where r = 0). Where on the circle is the
arm's swivel phi, scripted over time (minimum-jerk between waypoints), measured about u from the plane of
(u, a), a the arm's own fixed anatomical reference (default: forward, +x of the master base). Since a person's
elbow does not flip when the wrist passes under the shoulder, phi is not the controllers' psi: psi's reference
vector v may be parallel to S-W, a need not be there. While S-W stays put, psi = phi + const; `phi_for_psi`
gives the phi at which the arm has a wanted psi. Pure and deterministic: a function of t and the wrist.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from teleop.controllers.swivel import swivel_psi
from teleop.schema import spec, validate_instance

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class ArmGeometry:
    """The operator's arm, master base frame."""

    p_shoulder_m: Vec3 = spec(doc="the shoulder's position, master base frame [m]")
    upper_arm_m: float = spec(0.30, gt=0.1, le=0.5, doc="shoulder to elbow [m]")
    forearm_m: float = spec(0.27, gt=0.1, le=0.5, doc="elbow to wrist [m]")
    anatomical_reference: Vec3 = spec((1.0, 0.0, 0.0), doc="phi = 0 where the elbow lies in the plane of S-W "
                                                           "and this")

    def __post_init__(self):
        validate_instance(self)
        if sum(c * c for c in self.anatomical_reference) < 1e-18:
            raise ValueError(f"anatomical_reference = {list(self.anatomical_reference)}: must be non-zero")


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class OperatorArm:
    """Elbow position from the wrist and a scripted swivel phi(t): `points(t_s, p_wrist)` -> (S, E, W)."""

    def __init__(self, geometry: ArmGeometry, swivel: tuple[tuple[float, float], ...]):
        """swivel: (t_s, phi_rad) waypoints in time order (at least one); phi holds before the first and after
        the last, and moves with minimum-jerk timing between two."""
        if not swivel:
            raise ValueError("swivel: expected at least one (t_s, phi_rad) waypoint")
        times = [float(t) for t, _ in swivel]
        for i in range(1, len(times)):
            if not times[i] > times[i - 1]:
                raise ValueError(f"swivel[{i}] time {times[i]!r}: must be later than swivel[{i - 1}] {times[i - 1]!r}")
        self.geometry = geometry
        self._times = times
        self._phis = [float(p) for _, p in swivel]
        a = geometry.anatomical_reference
        n = math.sqrt(_dot(a, a))
        self._a = (a[0] / n, a[1] / n, a[2] / n)

    def phi(self, t_s: float) -> float:
        """The scripted swivel phi [rad] at t_s [s]."""
        times, phis = self._times, self._phis
        if t_s <= times[0]:
            return phis[0]
        if t_s >= times[-1]:
            return phis[-1]
        j = bisect.bisect_right(times, t_s) - 1
        tau = (t_s - times[j]) / (times[j + 1] - times[j])
        s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
        return phis[j] + s * (phis[j + 1] - phis[j])

    def elbow(self, p_wrist_m: Vec3, phi_rad: float) -> Vec3:
        """The elbow [m] for the wrist at p_wrist_m and swivel phi_rad."""
        g = self.geometry
        s = g.p_shoulder_m
        w = _sub(p_wrist_m, s)
        dist = math.sqrt(_dot(w, w))
        lu, lf = g.upper_arm_m, g.forearm_m
        if dist < 1e-9:
            raise ValueError(f"wrist {p_wrist_m} at the shoulder: the arm is undefined")
        u = (w[0] / dist, w[1] / dist, w[2] / dist)
        reach = min(max(dist, abs(lu - lf)), lu + lf)
        c = (lu * lu - lf * lf + reach * reach) / (2.0 * reach)
        r = math.sqrt(max(lu * lu - c * c, 0.0))
        a = self._a
        ap = _sub(a, tuple(_dot(a, u) * x for x in u))  # a projected onto the plane normal to u
        n = math.sqrt(_dot(ap, ap))
        if n < 1e-9:  # S-W along the anatomical reference: any perpendicular will do (a pose nobody takes)
            ap = _cross(u, (0.0, 1.0, 0.0) if abs(u[1]) < 0.9 else (1.0, 0.0, 0.0))
            n = math.sqrt(_dot(ap, ap))
        e1 = (ap[0] / n, ap[1] / n, ap[2] / n)
        e2 = _cross(u, e1)
        cp, sp = math.cos(phi_rad), math.sin(phi_rad)
        return tuple(s[i] + c * u[i] + r * (cp * e1[i] + sp * e2[i]) for i in range(3))

    def points(self, t_s: float, p_wrist_m: Vec3) -> tuple[Vec3, Vec3, Vec3]:
        """(shoulder, elbow, wrist) [m], master base frame, at t_s [s] with the wrist at p_wrist_m."""
        w = tuple(float(x) for x in p_wrist_m)
        return self.geometry.p_shoulder_m, self.elbow(w, self.phi(t_s)), w

    def phi_for_psi(self, p_wrist_m: Vec3, psi_rad: float, reference_vector: Vec3) -> float:
        """The phi at which the arm, wrist at p_wrist_m, has the swivel psi_rad about `reference_vector`."""
        w = _sub(p_wrist_m, self.geometry.p_shoulder_m)
        return psi_rad - swivel_psi(self._a, w, reference_vector)
