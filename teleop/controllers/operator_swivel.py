"""The operator's own swivel angle psi, from the elbow tracker's shoulder, elbow and wrist: what the master sends.

psi is the slave's definition (teleop.controllers.swivel): the angle about S-W from the plane of (S-W, v) to
the plane of (S-W, E-S), v the slave's reference vector. The operator's points are in the master's base frame,
so v is mapped there through the clutch's rotation, v_master = R_slave_master^T v_slave: an operator whose
elbow swings by some angle about the line shoulder-wrist asks the slave for the same swing about its own
shoulder-wrist line, whatever the two bases' orientations.

psi is undefined where the operator's elbow lies on the line S-W (arm stretched) or S-W is parallel to
v_master, and jumps near there. Within ElbowParams.singular_distance_m of either the sent psi is held; outside,
and when the tracker's sample is fresh, it moves toward the measured psi by at most max_rate_rad_s, so leaving
the singular region, a tracker coming back or the first sample after a loss never makes the sent psi jump.
Without any fresh sample yet, psi is None: the slave keeps the psi it had at engage. Pure and real-time safe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from teleop.controllers.swivel import slew_angle, swivel_psi_distance
from teleop.schema import spec

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class ElbowParams:
    """How the master turns the operator's arm into psi (master config `[elbow]`)."""

    reference_vector_slave: Vec3 = spec((0.0, 0.0, 1.0), doc="the slave's swivel.reference_vector (slave base "
                                                              "frame): psi is sent in the slave's definition")
    rotation_slave_master: Vec3 = spec((0.0, 0.0, 0.0), ge=-7.0, le=7.0,
                                       doc="the slave's engagement.rotation_slave_master [rad]: the clutch's "
                                           "rotation of the master base in the slave base")
    singular_distance_m: float = spec(0.03, gt=0, le=0.3, doc="psi is held while the operator's elbow is nearer "
                                                              "than this to the line S-W, or the wrist to the "
                                                              "reference line through S [m]")
    max_rate_rad_s: float = spec(3.0, gt=0, le=50.0, doc="the sent psi follows the operator's at most this fast "
                                                          "[rad/s]")

    def __post_init__(self):
        if sum(c * c for c in self.reference_vector_slave) < 1e-18:
            raise ValueError(f"reference_vector_slave = {list(self.reference_vector_slave)}: must be non-zero")


def _rotate_transposed(rv: Vec3, v: Vec3) -> Vec3:
    """R(rv)^T v for a rotation vector rv [rad] (Rodrigues with the angle negated)."""
    x, y, z = rv
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        return v
    kx, ky, kz = x / angle, y / angle, z / angle
    c, s = math.cos(-angle), math.sin(-angle)
    vx, vy, vz = v
    dot = kx * vx + ky * vy + kz * vz
    cx, cy, cz = ky * vz - kz * vy, kz * vx - kx * vz, kx * vy - ky * vx  # k x v
    return (vx * c + cx * s + kx * dot * (1 - c), vy * c + cy * s + ky * dot * (1 - c), vz * c + cz * s + kz * dot * (1 - c))


class OperatorSwivel:
    """psi to send, cycle by cycle, from the tracker's points. State: the psi sent last (None before any)."""

    def __init__(self, params: ElbowParams):
        self.params = params
        vx, vy, vz = _rotate_transposed(params.rotation_slave_master, params.reference_vector_slave)
        n = math.sqrt(vx * vx + vy * vy + vz * vz)
        self.reference_vector_master: Vec3 = (vx / n, vy / n, vz / n)
        self._threshold = params.singular_distance_m
        self._rate = params.max_rate_rad_s
        self.psi_rad: float | None = None
        self.measured_psi_rad = math.nan  # the operator's psi of the last fresh sample (nan: none or singular)
        self.singular_distance_m = math.nan  # its distance to the nearer singularity [m]
        self.held = True  # the last update held psi (singular, no fresh sample)

    def reset(self) -> None:
        """Forget the sent psi (a new start: the next fresh sample is taken as it is)."""
        self.psi_rad = None
        self.measured_psi_rad = math.nan
        self.held = True

    def update(self, p_shoulder_m: Vec3, p_elbow_m: Vec3, p_wrist_m: Vec3, fresh: bool, period_ns: int) -> float | None:
        """psi [rad] to send this cycle, or None (no tracker sample yet). Points in the master's base frame [m]
        (any common origin); fresh: they are a current sample; period_ns: time since the last update [ns]."""
        if not fresh:
            self.held = True
            self.measured_psi_rad = math.nan
            return self.psi_rad
        sx, sy, sz = p_shoulder_m
        ex, ey, ez = p_elbow_m
        wx, wy, wz = p_wrist_m
        psi, distance = swivel_psi_distance((ex - sx, ey - sy, ez - sz), (wx - sx, wy - sy, wz - sz),
                                            self.reference_vector_master)
        self.singular_distance_m = distance
        if not distance >= self._threshold:  # also catches a nan from degenerate points
            self.held = True
            self.measured_psi_rad = math.nan
            return self.psi_rad
        self.held = False
        self.measured_psi_rad = psi
        if self.psi_rad is None:
            self.psi_rad = psi
        else:
            self.psi_rad = slew_angle(self.psi_rad, psi, self._rate * period_ns * 1e-9)
        return self.psi_rad
