"""The master's workspace walls in a run: how far the handle went past them, how closely it followed its
reference, and what the operator pushed against there. Figures of `teleop sim --json` for every scenario.

- wall_penetration_max_mm: the largest distance of the handle (the encoders' forward kinematics) beyond any
  wall's plane, over the run; 0 when it never left the workspace box.
- handle_tracking_max_mm: the largest distance between the handle and its reference: the handle measured at
  the start of cycle k + 1 against the reference of cycle k, which the joints were to reach by then.
- walls: one entry per run of cycles in which the reference was beyond a wall's plane ("+x" is the upper x
  wall): when it began, how long it lasted, the handle's largest penetration, and the operator's push into the
  wall along its normal (the master JR3, largest and mean). A wall the operator feels holds the push while
  the handle stays at its plane.
"""

from __future__ import annotations

import numpy as np

from teleop.sim_hw.cycle_record import CycleRecord

AXES = "xyz"


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def summarize_walls(rec: CycleRecord, lo: np.ndarray, hi: np.ndarray, period_s: float) -> dict:
    """The figures of the module docstring for the workspace box [lo, hi] (3,) [m], master base frame."""
    p = rec.master_p_handle_m
    p_ref = rec.master_p_ref_m
    beyond = np.maximum(p - hi, lo - p)  # (n, 3): > 0 beyond a wall
    penetration = float(max(beyond.max(initial=0.0), 0.0))
    tracking = np.linalg.norm(p[1:] - p_ref[:-1], axis=1)
    force = rec.master_wrench_operator[:, :3]
    walls = []
    for axis in range(3):
        for sign, in_wall in ((+1, p_ref[:, axis] > hi[axis]), (-1, p_ref[:, axis] < lo[axis])):
            for start, end in _runs(in_wall):
                depth = sign * (p[start:end, axis] - (hi[axis] if sign > 0 else lo[axis]))
                push = sign * force[start:end, axis]
                name = f"{'+' if sign > 0 else '-'}{AXES[axis]}"
                walls.append({"wall": name, "t_start_s": round(start * period_s, 3),
                              "duration_s": round((end - start) * period_s, 3),
                              "penetration_max_mm": round(float(max(depth.max(), 0.0)) * 1e3, 3),
                              "push_max_n": round(float(push.max()), 3), "push_mean_n": round(float(push.mean()), 3)})
    walls.sort(key=lambda w: w["t_start_s"])
    return {"wall_penetration_max_mm": penetration * 1e3,
            "handle_tracking_max_mm": float(tracking.max(initial=0.0)) * 1e3,
            "walls": walls}
