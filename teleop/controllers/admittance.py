"""Master admittance law: M x'' + D x' = h_ext - h_r at the handle, 6-DoF, with a stiff workspace wall.

Translation and rotation are stepped with the exact ZOH discretisation (second_order.py), so the law is
stable at any sample time for every M, D > 0. Orientation is a unit quaternion integrated on the group
with the exact rotation increment of each sample. Where the reference position leaves the workspace box an
axis switches to the wall dynamics M x'' + (D + D_w) x' + K_w (x - bound) = f, also exact ZOH: a stiff
spring that the operator feels, never a clamp that would make the reference jump.

Two limits keep the reference where the master's joints can follow (reference_limits.py): a per-axis speed
limit passed to each step (the handle reference never moves faster on an axis; what the limit holds back is
felt as resistance, and it only ever removes energy), and `scale_last_step`, which takes back part of a
step that would ask a joint for more than it can do.
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers import quaternion as quat
from teleop.controllers.master_params import AdmittanceParams, WorkspaceParams
from teleop.controllers.second_order import SecondOrderZOH


_UNBOUNDED = ((-math.inf, math.inf),) * 3


def _coefficients(zoh: SecondOrderZOH) -> list[tuple[float, ...]]:
    """Per axis (a11, a12, a21, a22, b1, b2) as Python floats."""
    return [tuple(float(a[i]) for a in (zoh.a11, zoh.a12, zoh.a21, zoh.a22, zoh.b1, zoh.b2)) for i in range(3)]


def _axis_step(p, v, f, v_lo, v_hi, lo, hi, free, wall, dt) -> tuple[float, float]:
    """One translational axis over one sample, floats: (p, v) [m, m/s] under the force f [N], free inside
    [lo, hi] (coefficients `free`), the wall's spring beyond (`wall`); v and the displacement over the sample
    (divided by dt) held within [v_lo, v_hi]."""
    if p > hi or p < lo:
        bound = hi if p > hi else lo
        y = p - bound  # spring coordinate: deflection beyond the wall
        pn = wall[0] * y + wall[1] * v + wall[4] * f + bound
        vn = wall[2] * y + wall[3] * v + wall[5] * f
    else:  # k = 0: a11 = 1, a21 = 0
        pn = p + free[1] * v + free[4] * f
        vn = free[3] * v + free[5] * f
    if vn > v_hi:
        vn = v_hi
    elif vn < v_lo:
        vn = v_lo
    if pn - p > v_hi * dt:
        pn = p + v_hi * dt
    elif pn - p < v_lo * dt:
        pn = p + v_lo * dt
    return pn, vn


class Admittance:
    """Reference pose and twist of the handle, world frame, driven by the net wrench [f (N), tau (N m)].

    State: p_ref [m] (3,), v_ref [m/s] (3,), quat_ref [w, x, y, z], omega_ref [rad/s] (3,) world frame, each
    also as a tuple of floats (p_floats, v_floats, quat_floats, omega_floats). Set by the methods only.
    `lo`, `hi` [m] (3,): the workspace box; outside it the wall acts per axis.
    """

    def __init__(self, params: AdmittanceParams, workspace: WorkspaceParams, lo, hi, dt: float):
        self.lo = np.array(lo, dtype=float)
        self.hi = np.array(hi, dtype=float)
        if self.lo.shape != (3,) or self.hi.shape != (3,) or not np.all(self.lo < self.hi):
            raise ValueError(f"workspace box needs lo < hi, shape (3,); got lo={lo}, hi={hi}")
        mass = np.array(params.mass_kg)
        damping = np.array(params.damping_n_s_per_m)
        self._free = SecondOrderZOH(mass, damping, 0.0, dt)
        self._wall = SecondOrderZOH(
            mass, damping + workspace.wall_damping_n_s_per_m, workspace.wall_stiffness_n_per_m, dt
        )
        self._rot = SecondOrderZOH(np.array(params.inertia_kg_m2), np.array(params.damping_n_m_s_per_rad), 0.0, dt)
        self.dt = float(dt)
        self._lo, self._hi = self.lo.tolist(), self.hi.tolist()
        self._free_c, self._wall_c, self._rot_c = (_coefficients(z) for z in (self._free, self._wall, self._rot))
        self.reset(0.5 * (self.lo + self.hi), quat.IDENTITY)

    def reset(self, p_ref, quat_ref) -> None:
        """Start at rest at the given pose (e.g. the handle's measured pose at start-up)."""
        self._set(tuple(np.array(p_ref, dtype=float).tolist()), (0.0, 0.0, 0.0),
                  quat.normalized(*np.array(quat_ref, dtype=float).tolist()), (0.0, 0.0, 0.0))
        self._p_prev, self._quat_prev, self._dtheta = self.p_ref, self.quat_ref, (0.0, 0.0, 0.0)

    def _set(self, p: tuple, v: tuple, quat_ref: tuple, omega: tuple) -> None:
        """The state from floats, kept both as tuples of floats (p_floats, v_floats, quat_floats, omega_floats: for
        callers that compute on floats, without a conversion) and as fresh arrays (p_ref, v_ref, quat_ref,
        omega_ref)."""
        self.p_floats, self.v_floats, self.quat_floats, self.omega_floats = p, v, quat_ref, omega
        self.p_ref, self.v_ref = np.array(p), np.array(v)
        self.quat_ref, self.omega_ref = np.array(quat_ref), np.array(omega)

    def in_wall(self) -> np.ndarray:
        """Per-axis bool (3,): the reference is beyond the workspace box on that axis (wall_bits as an array)."""
        bits = self.wall_bits()
        return np.array([bool(bits >> i & 1) for i in range(3)])

    def wall_bits(self) -> int:
        """Bit i set when the reference is beyond the workspace box on axis i (scalars: cheap in the loop)."""
        (x, y, z), (x_lo, y_lo, z_lo), (x_hi, y_hi, z_hi) = self.p_floats, self._lo, self._hi
        return (x > x_hi or x < x_lo) | (y > y_hi or y < y_lo) << 1 | (z > z_hi or z < z_lo) << 2

    def step(self, wrench_net: np.ndarray, v_min_m_s=None, v_max_m_s=None) -> None:
        """Advance one sample with the net wrench h_ext - h_r [N, N m] (6,) held over it. Real-time safe.

        v_min_m_s <= 0 <= v_max_m_s, three floats each (or (3,) arrays) [m/s], optional (both or neither):
        per axis, the reference's velocity
        and its displacement over the sample (divided by dt) are held within [v_min, v_max].
        """
        self.step_floats(wrench_net.tolist(), v_min_m_s, v_max_m_s)

    def step_floats(self, wrench_net, v_min_m_s=None, v_max_m_s=None) -> None:
        """step for the net wrench as six Python floats (a sequence). Per-axis scalar arithmetic: for three axes it
        is several times cheaper than numpy on (3,) arrays."""
        fx, fy, fz, tx, ty, tz = wrench_net
        self._p_prev, self._quat_prev = self.p_ref, self.quat_ref
        if v_max_m_s is None:
            (v_lo_x, v_hi_x), (v_lo_y, v_hi_y), (v_lo_z, v_hi_z) = _UNBOUNDED
        else:  # floats (cheap), or arrays
            v_lo_x, v_lo_y, v_lo_z = v_min_m_s
            v_hi_x, v_hi_y, v_hi_z = v_max_m_s
        dt = self.dt
        (px, py, pz), (vx, vy, vz) = self.p_floats, self.v_floats
        (lx, ly, lz), (hx, hy, hz) = self._lo, self._hi
        (cx, cy, cz), (wx, wy, wz) = self._free_c, self._wall_c
        px, vx = _axis_step(px, vx, fx, v_lo_x, v_hi_x, lx, hx, cx, wx, dt)
        py, vy = _axis_step(py, vy, fy, v_lo_y, v_hi_y, ly, hy, cy, wy, dt)
        pz, vz = _axis_step(pz, vz, fz, v_lo_z, v_hi_z, lz, hz, cz, wz, dt)
        # rotation: exact increment of the angle over the sample (zero start), applied on the group
        (_, ax, _, ay, bx, by), (_, ex, _, ey, gx, gy), (_, ix, _, iy, jx, jy) = self._rot_c
        ox, oy, oz = self.omega_floats
        self._dtheta = dtheta = (ax * ox + bx * tx, ex * oy + gx * ty, ix * oz + jx * tz)
        self._set((px, py, pz), (vx, vy, vz),
                  quat.normalized(*quat.hamilton(*quat.quaternion_of(*dtheta), *self.quat_floats)),
                  (ay * ox + by * tx, ey * oy + gy * ty, iy * oz + jy * tz))

    def scale_last_step(self, s: float) -> None:
        """Take only the fraction s in [0, 1] of the last step: the pose moves s times as far from where the step
        started (the rotation by s times its angle about the same axis), with s times the velocities; s = 0 puts
        the reference back where it was, at rest. Real-time safe."""
        if not 0.0 <= s <= 1.0:
            raise ValueError(f"step fraction s = {s!r}: allowed 0 <= s <= 1")
        p_ref = self._p_prev + s * (self.p_ref - self._p_prev)
        dx, dy, dz = self._dtheta = tuple(s * a for a in self._dtheta)  # so that a second call composes
        self._set(tuple(p_ref.tolist()), tuple((s * self.v_ref).tolist()),
                  quat.normalized(*quat.hamilton(*quat.quaternion_of(dx, dy, dz), *self._quat_prev.tolist())),
                  tuple((s * self.omega_ref).tolist()))
