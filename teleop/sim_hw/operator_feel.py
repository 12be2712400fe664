"""What the operator feels and applies, beside what the slave meets: figures of `teleop sim --json`.

- Free-space force the operator feels: the hand's force on the handle (master JR3) on free-space samples,
  with the drift of the operator's intent taken out. Moving the admittance along the intent takes a slow force
  (M a + D v, and the hand-admittance mode near 1.5 Hz that a move excites); what remains after subtracting
  the force's centred moving average over FEEL_WINDOW_S is what the hand feels as vibration, a buzz. The
  average's response is sinc(f W) (W = 0.1 s: zero at 10, 20, 30 Hz, under 0.22 in magnitude above 10 Hz), so
  the remainder keeps 0.78-1.22 of anything above 10 Hz, 14 % at 3 Hz and 2 % at 1 Hz.
- Free-space torque the operator applies: the hand's moment on the handle on free-space samples, whole (turning
  the handle against the admittance is the effort this figure is about).
- Contact torque the slave measures: the slave JR3's moment on contact samples, whole.

Each is given per axis [x, y, z] in the slave base frame (the operator's wrench rotated by R_slave_master, as in
the force tracking), as the rms and the peak (largest magnitude); None where the phase did not occur.
"""

from __future__ import annotations

import numpy as np

from teleop.sim_hw.cycle_record import CycleRecord

FEEL_WINDOW_S = 0.1  # under twice the free-space guard, so the average never reaches into contact


def _centred_moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Per column, the mean over the `window` samples centred on each sample (fewer at the ends)."""
    c = np.concatenate((np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)))
    idx = np.arange(x.shape[0])
    lo = np.clip(idx - window // 2, 0, x.shape[0])
    hi = np.clip(idx + window // 2 + 1, 0, x.shape[0])
    return (c[hi] - c[lo]) / (hi - lo)[:, None]


def _per_axis(x: np.ndarray, mask: np.ndarray) -> tuple[list[float] | None, list[float] | None]:
    """(rms, peak |x|) per column over the masked samples, or (None, None) when none is masked."""
    if not mask.any():
        return None, None
    sel = x[mask]
    return np.sqrt(np.mean(sel * sel, axis=0)).tolist(), np.abs(sel).max(axis=0).tolist()


def operator_feel(rec: CycleRecord, R_slave_master: np.ndarray, period_s: float, free: np.ndarray,
                  contact: np.ndarray) -> dict:
    """The figures of the module docstring; free and contact are the sample masks of metrics.phase_masks."""
    force = rec.master_wrench_operator[:, :3] @ R_slave_master.T
    torque = rec.master_wrench_operator[:, 3:] @ R_slave_master.T
    window = max(1, int(round(FEEL_WINDOW_S / period_s)))
    felt = force - _centred_moving_average(force, window) if len(rec) else force
    force_rms, force_peak = _per_axis(felt, free)
    torque_rms, torque_peak = _per_axis(torque, free)
    contact_rms, contact_peak = _per_axis(rec.slave_wrench_measured[:, 3:], contact)
    return {
        "free_space_force_rms_n": force_rms,
        "free_space_force_peak_n": force_peak,
        "free_space_torque_rms_nm": torque_rms,
        "free_space_torque_peak_nm": torque_peak,
        "contact_torque_rms_nm": contact_rms,
        "contact_torque_peak_nm": contact_peak,
    }
