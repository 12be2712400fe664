"""What a run of the lockstep simulation achieved: the figures of `teleop sim --json` and report.json.

Phases. Contact samples are those where the tool touches the environment and the contact force exceeds
CONTACT_FORCE_N (a tool leaving a soft surface faster than it springs back still overlaps it, with no force).
Free-space samples are engaged samples at least FREE_SPACE_GUARD_S away from any touching and from any change
of the clutch, so the transients of making and breaking contact count as neither.

Tracking is measured between what the slave is commanded and what it does at the same instant (its lag counts
against it): the tool pose against the master's pose as the slave received it (one link delay old) mapped by
the clutch, and the operator's force at the master's JR3 (rotated into the slave's base frame) against the
slave's JR3.

Contact stability ("no sustained oscillation once contact settles"). Contact phases are the runs of contact
samples (touching with more than CONTACT_FORCE_N) with gaps shorter than BOUNCE_GAP_S bridged, so that a bouncing tool makes one phase with gaps rather
than many short phases. Each phase longer than STABLE_MIN_PHASE_S is judged on its second half (at least STABLE_SETTLE_S after it began): a transient such
as an impact or the tool dropping into a socket has died out there, a sustained oscillation has not. The
contact force magnitude minus its 50 ms moving average is the oscillation; the phase is stable when the
oscillation's RMS stays below STABLE_RELATIVE of the mean force (or STABLE_FLOOR_N, whichever is larger) and
the tool stays on the surface (gaps under STABLE_MAX_GAP_FRACTION of that part: a tool that bounces spends
far more time off it; a single chatter as it lifts off does not count). With no phase long enough to judge,
contact_stable is None.
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers import quaternion as quat
from teleop.controllers.swivel import wrap_angle
from teleop.sim_hw.cycle_record import CycleRecord
from teleop.sim_hw.operator_feel import operator_feel

FREE_SPACE_GUARD_S = 0.3
CONTACT_FORCE_N = 0.5
STABLE_MIN_PHASE_S = 0.6
STABLE_SETTLE_S = 0.3
STABLE_RELATIVE = 0.05
STABLE_FLOOR_N = 0.3
OSCILLATION_WINDOW_S = 0.05
BOUNCE_GAP_S = 0.1
STABLE_MAX_GAP_FRACTION = 0.02


def _dilate(mask: np.ndarray, n: int) -> np.ndarray:
    """True within n samples of any true sample."""
    if n <= 0 or not mask.any():
        return mask.copy()
    c = np.concatenate(([0], np.cumsum(mask.astype(np.int64))))
    idx = np.arange(mask.size)
    lo = np.clip(idx - n, 0, mask.size)
    hi = np.clip(idx + n + 1, 0, mask.size)
    return (c[hi] - c[lo]) > 0


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each run of true samples."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def phase_masks(rec: CycleRecord, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(free-space mask, contact mask), each (n,) bool."""
    guard = int(round(FREE_SPACE_GUARD_S / period_s))
    touching = rec.env_in_contact.astype(bool)
    contact = touching & (np.linalg.norm(rec.slave_wrench_true[:, :3], axis=1) > CONTACT_FORCE_N)
    engaged = rec.engaged.astype(bool)
    clutch_change = np.zeros_like(engaged)
    clutch_change[1:] = engaged[1:] != engaged[:-1]
    free = engaged & ~_dilate(touching, guard) & ~_dilate(clutch_change, guard)
    free[: guard] = False  # both loops settling at start-up is not tracking
    return free, contact & engaged


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _bridge(mask: np.ndarray, max_gap: int) -> np.ndarray:
    """mask with its false gaps of at most max_gap samples between two true runs filled."""
    out = mask.copy()
    runs = _runs(mask)
    for (_, end), (start, _) in zip(runs, runs[1:]):
        if start - end <= max_gap:
            out[end:start] = True
    return out


def contact_stability(rec: CycleRecord, touching: np.ndarray, period_s: float) -> tuple[bool | None, list[dict]]:
    """(all judged phases stable, or None if none was judged; one dict per judged phase with its figures)."""
    force = np.linalg.norm(rec.slave_wrench_true[:, :3], axis=1)
    window = max(1, int(round(OSCILLATION_WINDOW_S / period_s)))
    settle = int(round(STABLE_SETTLE_S / period_s))
    phases = []
    for start, end in _runs(_bridge(touching, int(round(BOUNCE_GAP_S / period_s)))):
        if (end - start) * period_s < STABLE_MIN_PHASE_S:
            continue
        start_judged = start + max(settle, (end - start) // 2)
        f = force[start_judged: end]
        kernel = np.ones(window) / window
        smooth = np.convolve(f, kernel, mode="same")
        inner = slice(window, max(window, f.size - window))  # the moving average is biased at the ends
        oscillation = _rms((f - smooth)[inner])
        mean = float(np.mean(f))
        gaps = float(np.mean(~touching[start_judged: end]))
        bounced = gaps > STABLE_MAX_GAP_FRACTION
        stable = (oscillation <= max(STABLE_RELATIVE * mean, STABLE_FLOOR_N)) and not bounced
        phases.append({"t_start_s": round(start * period_s, 3), "duration_s": round((end - start) * period_s, 3),
                       "mean_force_n": round(mean, 3), "oscillation_rms_n": round(oscillation, 4),
                       "gap_fraction": round(gaps, 4), "stable": stable})
    return (all(p["stable"] for p in phases) if phases else None), phases


def _stale_cycles(rec: CycleRecord) -> int:
    """Cycles without a new command at the slave, counted from the first command's arrival."""
    fresh = np.flatnonzero(rec.link_command_age_cycles == 0)
    return int(np.count_nonzero(rec.link_command_age_cycles[fresh[0]:] > 0)) if fresh.size else len(rec)


def summarize(rec: CycleRecord, R_slave_master: np.ndarray, period_s: float, packets_lost: int = 0) -> dict:
    """The run's figures (see the module docstring); NaN where a phase did not occur."""
    free, contact = phase_masks(rec, period_s)
    pos_err = np.linalg.norm(rec.slave_p_tool_m - rec.slave_p_desired_m, axis=1)
    ang_err = np.array([np.linalg.norm(quat.error_vector(a, b))
                        for a, b in zip(rec.slave_quat_tool[free], rec.slave_quat_desired[free])])
    f_operator = rec.master_wrench_operator[:, :3] @ R_slave_master.T
    f_slave = rec.slave_wrench_measured[:, :3]
    force_err = np.linalg.norm(f_operator - f_slave, axis=1)
    f_true = np.linalg.norm(rec.slave_wrench_true[:, :3], axis=1)
    lateral = np.linalg.norm(rec.slave_wrench_true[:, :2], axis=1)
    engaged = rec.engaged.astype(bool)
    psi_err = np.array([wrap_angle(a - b) for a, b in
                        zip(rec.slave_psi_rad[engaged].tolist(), rec.slave_psi_desired_rad[engaged].tolist())])
    stable, phases = contact_stability(rec, contact, period_s)
    peak = float(f_true.max()) if f_true.size else 0.0
    force_rms = _rms(force_err[contact])
    return {
        "sim_time_s": round(len(rec) * period_s, 6),
        "free_space_s": round(float(free.sum()) * period_s, 3),
        "contact_s": round(float(contact.sum()) * period_s, 3),
        "position_rms_mm": _rms(pos_err[free]) * 1e3,
        "position_max_mm": float(pos_err[free].max()) * 1e3 if free.any() else float("nan"),
        "orientation_rms_deg": math.degrees(_rms(ang_err)),
        "force_tracking_rms_n": force_rms,
        "force_tracking_relative": force_rms / peak if peak > 0 else float("nan"),
        "peak_contact_force_n": peak,
        "peak_lateral_force_n": float(lateral[contact].max()) if contact.any() else 0.0,
        "contact_stable": stable,
        "contact_phases": phases,
        "elbow_rms_deg": math.degrees(_rms(psi_err)),
        "screw_turns": float(rec.env_screw_turns[-1]) if len(rec) else 0.0,
        "link_lost": int(packets_lost),
        "link_stale_cycles": _stale_cycles(rec),
        **operator_feel(rec, R_slave_master, period_s, free, contact),
    }
