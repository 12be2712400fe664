"""The elbow swivel angle psi of an S-R-S arm, its closed-form gradient and its singularity distances.

With the shoulder S, elbow E and wrist W (world frame, [m]) let d = E - S and w = W - S. When S, W and the
tool are held, the elbow can only swivel about the axis S-W; psi measures that swivel as the angle, about w,
from the plane spanned by (w, v) to the plane spanned by (w, d), v being a fixed reference vector:

    psi = atan2(|w| w.(v x d), |w|^2 (v.d) - (v.w)(w.d))          in (-pi, pi]

Both arguments are |w|^2 times the sine and cosine of the angle between the projections of v and d onto the
plane normal to w, so no projection, normalisation or cross product of vectors is needed; only the scale of
v is irrelevant (psi depends on its direction only).

Algorithmic singularities (both atan2 arguments vanish, psi is undefined and its gradient unbounded):
- the elbow on the line S-W (arm stretched or folded): distance of E from that line, `elbow_offset_m`;
- S-W parallel to v: distance of W from the line through S along v, `wrist_offset_m`.
Near them the gradient grows like 1 / distance: a small change of q changes psi by a lot. Callers compare
min(elbow_offset_m, wrist_offset_m) with a threshold (SwivelParams.singular_distance_m) and relax psi there.

The functions take 3-sequences of Python floats (tuples or lists; numpy arrays work but cost more) and do
their arithmetic on scalars: this is hot code of the 1 kHz loop. They are pure and real-time safe.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

TWO_PI = 2.0 * math.pi
# below this |(X, Y)|^2 [m^8] the gradient is reported as zero instead of dividing by (almost) nothing
_GRADIENT_FLOOR = 1e-40

Vec3 = Sequence[float]


class SwivelTerms(NamedTuple):
    """psi, its gradient and the distances to its singularities for one (d, w, v)."""

    psi: float  # [rad], in (-pi, pi]
    grad_d: tuple[float, float, float]  # dpsi/dd [rad/m], d = E - S
    grad_w: tuple[float, float, float]  # dpsi/dw [rad/m], w = W - S
    elbow_offset_m: float  # distance of E from the line S-W
    wrist_offset_m: float  # distance of W from the line through S along v

    @property
    def singular_distance_m(self) -> float:
        """The smaller of the two distances: 0 at an algorithmic singularity."""
        return min(self.elbow_offset_m, self.wrist_offset_m)


def wrap_angle(a: float) -> float:
    """a [rad] wrapped to (-pi, pi]."""
    a = math.remainder(a, TWO_PI)
    return a + TWO_PI if a <= -math.pi else a


def swivel_angle(p_shoulder: Vec3, p_elbow: Vec3, p_wrist: Vec3, v: Vec3) -> float:
    """psi [rad] in (-pi, pi] from the points S, E, W (world frame, [m]) and the reference vector v (world)."""
    sx, sy, sz = p_shoulder
    ex, ey, ez = p_elbow
    qx, qy, qz = p_wrist
    return swivel_psi((ex - sx, ey - sy, ez - sz), (qx - sx, qy - sy, qz - sz), v)


def swivel_psi(d: Vec3, w: Vec3, v: Vec3) -> float:
    """psi alone, as in swivel_terms (d = E - S, w = W - S), for callers that need no gradient."""
    dx, dy, dz = d
    wx, wy, wz = w
    vx, vy, vz = v
    n2 = wx * wx + wy * wy + wz * wz
    t = wx * (vy * dz - vz * dy) + wy * (vz * dx - vx * dz) + wz * (vx * dy - vy * dx)  # w.(v x d)
    x = n2 * (vx * dx + vy * dy + vz * dz) - (vx * wx + vy * wy + vz * wz) * (wx * dx + wy * dy + wz * dz)
    psi = math.atan2(math.sqrt(n2) * t, x)
    return math.pi if psi == -math.pi else psi


def swivel_psi_distance(d: Vec3, w: Vec3, v: Vec3) -> tuple[float, float]:
    """(psi [rad], singular distance [m]) as swivel_terms gives them, without the gradient: for callers that
    only need to know whether psi is defined well enough to use (the operator's swivel on the master)."""
    dx, dy, dz = d
    wx, wy, wz = w
    vx, vy, vz = v
    n2 = wx * wx + wy * wy + wz * wz
    t = wx * (vy * dz - vz * dy) + wy * (vz * dx - vx * dz) + wz * (vx * dy - vy * dx)  # w.(v x d)
    x = n2 * (vx * dx + vy * dy + vz * dz) - (vx * wx + vy * wy + vz * wz) * (wx * dx + wy * dy + wz * dz)
    n = math.sqrt(n2)
    psi = math.atan2(n * t, x)
    mx, my, mz = dy * wz - dz * wy, dz * wx - dx * wz, dx * wy - dy * wx  # d x w
    elbow_offset = math.sqrt(mx * mx + my * my + mz * mz) / n if n > 0.0 else math.sqrt(dx * dx + dy * dy + dz * dz)
    ux, uy, uz = wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx  # w x v
    wrist_offset = math.sqrt((ux * ux + uy * uy + uz * uz) / (vx * vx + vy * vy + vz * vz))
    return (math.pi if psi == -math.pi else psi), min(elbow_offset, wrist_offset)


def swivel_terms(d: Vec3, w: Vec3, v: Vec3) -> SwivelTerms:
    """psi and its gradient w.r.t. d = E - S and w = W - S (closed form), plus both singularity distances.

    v must be non-zero (it need not be a unit vector). At a singularity psi is atan2(0, 0) = 0 and the
    gradient is returned as zeros: the caller must have relaxed psi before it gets there.
    """
    return SwivelTerms(*swivel_terms_raw(d, w, v))


def swivel_terms_raw(d: Vec3, w: Vec3, v: Vec3) -> tuple:
    """`swivel_terms` as a plain tuple in SwivelTerms' field order (saves the named tuple in hot loops)."""
    dx, dy, dz = d
    wx, wy, wz = w
    vx, vy, vz = v
    cx = vy * dz - vz * dy  # c = v x d
    cy = vz * dx - vx * dz
    cz = vx * dy - vy * dx
    ux = wy * vz - wz * vy  # u = w x v
    uy = wz * vx - wx * vz
    uz = wx * vy - wy * vx
    vd = vx * dx + vy * dy + vz * dz
    vw = vx * wx + vy * wy + vz * wz
    wd = wx * dx + wy * dy + wz * dz
    n2 = wx * wx + wy * wy + wz * wz
    n = math.sqrt(n2)
    t = wx * cx + wy * cy + wz * cz  # w.(v x d)
    x = n2 * vd - vw * wd
    y = n * t
    psi = math.atan2(y, x)
    if psi == -math.pi:
        psi = math.pi

    # distances from cross products: exact near zero, where sqrt(|a|^2 - (a.b)^2) would lose half the digits
    mx = dy * wz - dz * wy  # d x w
    my = dz * wx - dx * wz
    mz = dx * wy - dy * wx
    cross_dw = math.sqrt(mx * mx + my * my + mz * mz)
    elbow_offset = cross_dw / n if n > 0.0 else math.sqrt(dx * dx + dy * dy + dz * dz)
    wrist_offset = math.sqrt((ux * ux + uy * uy + uz * uz) / (vx * vx + vy * vy + vz * vz))

    r2 = x * x + y * y
    if r2 <= _GRADIENT_FLOOR or n2 <= 0.0:
        zero = (0.0, 0.0, 0.0)
        return psi, zero, zero, elbow_offset, wrist_offset
    # dpsi = (x dy - y dx) / r2
    a = x / r2
    b = y / r2
    # dY/dd = n (w x v); dX/dd = n2 v - vw w
    an = a * n
    gd = (
        an * ux - b * (n2 * vx - vw * wx),
        an * uy - b * (n2 * vy - vw * wy),
        an * uz - b * (n2 * vz - vw * wz),
    )
    # dY/dw = (t / n) w + n (v x d); dX/dw = 2 vd w - wd v - vw d
    at = a * t / n
    vd2 = 2.0 * vd
    gw = (
        at * wx + an * cx - b * (vd2 * wx - wd * vx - vw * dx),
        at * wy + an * cy - b * (vd2 * wy - wd * vy - vw * dy),
        at * wz + an * cz - b * (vd2 * wz - wd * vz - vw * dz),
    )
    return psi, gd, gw, elbow_offset, wrist_offset


def slew_angle(current: float, target: float, max_step: float) -> float:
    """current [rad] moved toward target [rad] the shorter way round by at most max_step [rad] (>= 0), wrapped
    to (-pi, pi]: the rate limit both sides put on psi so that a step of the target never becomes a jump."""
    error = wrap_angle(target - current)
    if error > max_step:
        error = max_step
    elif error < -max_step:
        error = -max_step
    return wrap_angle(current + error)
