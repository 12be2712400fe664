"""Does a scenario fit the slave arm at its home pose? Checked before a run, with the run's own IK.

The scenario's intent is tool offsets and rotations relative to the tool's start pose; whether the arm can
follow depends on where it starts. Each waypoint, and SEGMENT_SAMPLES points between neighbours (offsets and
rotation vectors interpolated linearly, as near the minimum-jerk path as matters for reach), is solved by the
slave's configuration control (the same damped Newton with joint limits the pipeline runs, psi held at its
start value as the pipeline holds it) warm-started from the previous point. A target the solution misses by
more than POSITION_MISS_M or ORIENTATION_MISS_RAD is out of reach: the run would drive the arm into a joint
limit or the stretched pose there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teleop.controllers import quaternion as quat
from teleop.controllers.configuration_control import ConfigurationControl
from teleop.sim_hw.scenarios import Scenario

SEGMENT_SAMPLES = 4  # interior points checked between two waypoints
POSITION_MISS_M = 1e-3
ORIENTATION_MISS_RAD = math.radians(0.5)
MAX_ITERATIONS = 300
AT_LIMIT_RAD = 1e-3  # a joint this close to a limit is reported as at it


@dataclass(frozen=True)
class ReachMiss:
    """The first target of a scenario the arm cannot reach from its home pose."""

    t_s: float
    offset_m: tuple[float, float, float]
    rotation_rad: tuple[float, float, float]
    position_miss_m: float
    orientation_miss_rad: float
    joints_at_limit: tuple[str, ...]
    worst_position_miss_m: float  # the largest position miss over the whole script
    worst_t_s: float

    def describe(self, scenario: str) -> str:
        limited = f"; at their limits: {', '.join(self.joints_at_limit)}" if self.joints_at_limit else ""
        worst = (f"; the largest miss is {1e3 * self.worst_position_miss_m:.1f} mm at t = {self.worst_t_s:.2f} s"
                 if self.worst_position_miss_m > self.position_miss_m else "")
        return (f"scenario {scenario!r} does not fit the arm at this home pose: its target at t = {self.t_s:.2f} s "
                f"(tool offset [{', '.join(f'{v:.3g}' for v in self.offset_m)}] m, rotation "
                f"[{', '.join(f'{v:.3g}' for v in self.rotation_rad)}] rad) is out of reach by "
                f"{1e3 * self.position_miss_m:.1f} mm and {math.degrees(self.orientation_miss_rad):.2f} deg{limited}{worst}")


def _targets(scenario: Scenario):
    """(t, offset (3,), rotation vector (3,)) along the script: waypoints and points between them, where the slave
    follows them (clutch engaged; the intent of a scenario in the master's frame moves only the master)."""
    if scenario.intent_frame != "slave":
        return
    w = scenario.waypoints
    for a, b in zip(w, w[1:] + w[-1:]):
        oa, ob = np.array(a.offset_m, dtype=float), np.array(b.offset_m, dtype=float)
        ra, rb = np.array(a.rotation_rad, dtype=float), np.array(b.rotation_rad, dtype=float)
        steps = 1 if b is a else SEGMENT_SAMPLES + 1
        for i in range(steps):
            s = i / steps
            if not scenario.engaged(a.t_s + s * (b.t_s - a.t_s)):  # released: the slave holds, nothing to reach
                continue
            yield a.t_s + s * (b.t_s - a.t_s), oa + s * (ob - oa), ra + s * (rb - ra)


def first_unreachable(ik: ConfigurationControl, q_home: np.ndarray, scenario: Scenario,
                      joint_names: tuple[str, ...], until_s: float = math.inf) -> ReachMiss | None:
    """The first target of `scenario` up to until_s (relative to the tool pose at q_home) the arm misses, or
    None when it reaches them all."""
    kin = ik.kinematics
    q = np.array(q_home, dtype=float)
    p0, quat0, psi0 = kin.forward(q)
    first, worst_m, worst_t = None, 0.0, 0.0
    for t, offset, rotation in _targets(scenario):
        if t > until_s:
            break
        p_target = p0 + offset
        quat_target = quat.multiply(quat.from_rotation_vector(rotation), quat0)
        result = ik.solve(q, p_target, quat_target, psi0, max_iterations=MAX_ITERATIONS,
                          tolerance_m=1e-6, tolerance_rad=1e-5)
        p, quat_now, _ = kin.forward(result.q)
        miss_m = float(np.linalg.norm(p_target - p))
        miss_rad = float(np.linalg.norm(quat.error_vector(quat_target, quat_now)))
        if miss_m > POSITION_MISS_M or miss_rad > ORIENTATION_MISS_RAD:
            if miss_m > worst_m:
                worst_m, worst_t = miss_m, t
            if first is None:
                at_limit = tuple(n for n, v, lo, hi in zip(joint_names, result.q, kin.q_min, kin.q_max)
                                 if v - lo < AT_LIMIT_RAD or hi - v < AT_LIMIT_RAD)
                first = (round(t, 6), tuple(offset.tolist()), tuple(rotation.tolist()), miss_m, miss_rad, at_limit)
        q = result.q  # the arm goes on from where it got (as the run's warm start does)
    if first is None:
        return None
    return ReachMiss(*first, worst_m, round(worst_t, 6))
