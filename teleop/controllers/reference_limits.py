"""Keeping the master's joint reference where the joints can follow without ever breaking (4)-(6).

Clipping each joint of a reference on its own makes the clipped vector a configuration that is no pose of the
handle at all (q1..q4 no longer act as the two prismatic pairs of (4)-(5)), and the arm runs off toward the
inverse function's singular edge. Instead the limits act on the task-space reference, which is then mapped
through the exact inverse function, so the joint reference is always a pose:

1. `axis_speed_limits`: per-axis speed limits of the handle reference [m/s] from the inverse function's
   Jacobian, so that the translation alone never asks a joint for more than its velocity limit. Each joint's
   limit is shared equally among the axes that move it: with n_j axes moving joint j,
   v_max_i = min_j qdot_max_j / (n_j |J_ji|) gives sum_i |J_ji| v_max_i <= qdot_max_j for every joint. Near an
   edge of the domain |J| grows without bound, so the allowed speed falls to zero there.
2. `wall_approach_bounds`: toward each wall of the workspace box the reference may move only as fast as it can
   still slow down, at a set deceleration, to a set entry speed at the wall's plane: v <= sqrt(v_e^2 + 2 a d)
   at distance d. The wall's spring then stops a reference that arrives at v_e within v_e / omega_wall (below
   a millimetre), and the joints are never asked to brake harder than a; away from a wall nothing is limited.
3. `step_scale`: the largest fraction s in [0, 1] of a whole joint step (translation and rotation together)
   that keeps every joint within its velocity limit and its position limits. The caller takes s of the
   task-space step (admittance.scale_last_step) and maps it again, so the scaled reference is still a pose and
   the handle keeps the direction of its motion.

Pure and real-time safe: small arrays or floats; `ColumnScaledSpeedLimits` holds only constants.
"""

from __future__ import annotations

import math

import numpy as np

# a joint with |J_ji| below this [rad/m] does not move with axis i (the structural zeros of the Jacobian)
COUPLING_FLOOR = 1e-12


def axis_speed_limits(jac_joint_per_m: np.ndarray, velocity_limit_rad_s: np.ndarray) -> np.ndarray:
    """Per-axis speed limits [m/s] (k,) of a task-space reference for the joint Jacobian (n, k) [rad/m].

    With |v_i| <= limit_i on every axis, |J v|_j <= velocity_limit_rad_s[j] for every joint j (n,). An axis
    that moves no joint gets an infinite limit.
    """
    coupling = np.abs(jac_joint_per_m)  # (n, k)
    moves = coupling > COUPLING_FLOOR
    axes_per_joint = np.count_nonzero(moves, axis=1)  # (n,)
    share = velocity_limit_rad_s / np.maximum(axes_per_joint, 1)  # each axis's share of the joint's limit
    with np.errstate(divide="ignore"):
        per_joint = np.where(moves, share[:, None] / np.where(moves, coupling, 1.0), np.inf)
    return per_joint.min(axis=0)


class ColumnScaledSpeedLimits:
    """axis_speed_limits for a Jacobian whose every column is a fixed vector times one scalar, at the cost of one
    division per axis: the limit of axis i is then a constant over |J[r_i, i]|, r_i a row that column moves.

    The inverse function (4)-(6) is such a map (x moves q3, q4 in proportion to d acos(x / 2 l3)/dx, y moves
    q1..q3 in proportion to dq1/dy, z moves q6, q7 to dq6/dz), and so is T J for the linear assemble T.
    jac_at (n, k): the Jacobian at one point, joint_map (m, n): the linear map to the limited joints, whose
    velocity limits are velocity_limit_rad_s (m,).
    """

    def __init__(self, jac_at: np.ndarray, joint_map: np.ndarray, velocity_limit_rad_s: np.ndarray):
        jac_at = np.asarray(jac_at, dtype=float)
        limits = axis_speed_limits(joint_map @ jac_at, velocity_limit_rad_s)
        rows = np.argmax(np.abs(jac_at), axis=0)
        self._entries = tuple((int(r), i) for i, r in enumerate(rows))
        self._flat = tuple(r * jac_at.shape[1] + i for r, i in self._entries)  # the same entries, row-major
        self._constants = tuple(float(lim * abs(jac_at[r, i])) for i, (r, lim) in enumerate(zip(rows, limits)))

    def __call__(self, jac: np.ndarray) -> list[float]:
        """Per-axis speed limits [m/s] (k floats) at the point where the Jacobian is `jac` (n, k)."""
        return [c / abs(jac.item(r, i)) for (r, i), c in zip(self._entries, self._constants)]  # item: a float

    def of_floats(self, jac_row_major) -> list[float]:
        """The same limits for the Jacobian given as its n k entries, row by row (floats: no array to index)."""
        return [c / abs(jac_row_major[j]) for j, c in zip(self._flat, self._constants)]


def wall_approach_bounds(p_ref, lo, hi, deceleration_m_s2: float, entry_speed_m_s: float,
                         speed_limit_m_s=(math.inf, math.inf, math.inf)) -> tuple[list[float], list[float]]:
    """(v_min, v_max) [m/s], three floats each, for a reference at p_ref [m] in the box [lo, hi] [m] (three
    floats each, or (3,) arrays), each also within +-speed_limit_m_s (three floats, e.g. axis_speed_limits).

    v_max = sqrt(v_e^2 + 2 a max(hi - p, 0)) toward the upper walls, v_min = -sqrt(v_e^2 + 2 a max(p - lo, 0))
    toward the lower ones; beyond a wall's plane the speed deeper into it is v_e. Floats: for three axes they
    cost a fraction of numpy's calls.
    """
    a2 = 2.0 * deceleration_m_s2
    e2 = entry_speed_m_s * entry_speed_m_s
    v_min, v_max = [], []
    for p, low, high, limit in zip(p_ref, lo, hi, speed_limit_m_s):
        d = high - p
        v = math.sqrt(e2 + a2 * d) if d > 0.0 else entry_speed_m_s
        v_max.append(v if v < limit else limit)
        d = p - low
        v = math.sqrt(e2 + a2 * d) if d > 0.0 else entry_speed_m_s
        v_min.append(-v if v < limit else -limit)
    return v_min, v_max


def step_scale(q_prev: np.ndarray, q_next: np.ndarray, max_step: np.ndarray, q_min: np.ndarray,
               q_max: np.ndarray) -> tuple[float, int]:
    """(s, j): the largest s in [0, 1] with q_prev + s (q_next - q_prev) inside every limit, and the joint j
    that bounds it (-1 when s = 1). All arrays (n,) [rad].

    Limits: |s step_j| <= max_step_j (the velocity limit times the period) and q_min <= q <= q_max. A joint that
    is already outside its position limits may move back toward them but no further out. NaN anywhere gives
    (0, the first NaN joint or 0).
    """
    step = q_next - q_prev
    # the interval each joint may move in: [lo_j, hi_j] around zero
    lo = np.maximum(-max_step, np.minimum(q_min - q_prev, 0.0))
    hi = np.minimum(max_step, np.maximum(q_max - q_prev, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        still = np.where(step == 0.0, np.inf, np.nan)  # a NaN step fits nowhere
        fraction = np.where(step > 0.0, hi / step, np.where(step < 0.0, lo / step, still))
    j = int(np.argmin(fraction))  # argmin returns the first NaN, if any
    s = float(fraction[j])
    if not s >= 0.0:  # NaN
        return 0.0, j
    return (1.0, -1) if s >= 1.0 else (s, j)
