"""Figures of a camera head following the operator's head, from per-cycle records.

- pointing error: the geodesic angle between the operator's head and the cameras (as measured by the
  drives), rms and max [deg], over the cycles where the head was tracked and the command engaged;
- latency from a head motion to the camera head's motion, per cycle while the camera head moves: the time
  since the head last passed the angle the cameras are at now, in the same direction of motion (pan and tilt
  pooled), within MAX_LATENCY_S. It contains everything between the operator and the cameras: the tracker's
  sampling, the link, the head's CAN cycle, the rate limits (a head turning faster than the camera head may
  shows as a longer latency, as the operator sees it) and the drives' position loops. p50, p99 [ms].
Pure numpy; no I/O.
"""

from __future__ import annotations

import math

import numpy as np

MAX_LATENCY_S = 0.5
MOVING_DEG_S = 5.0
"""The camera head counts as moving on an axis faster than this: below it the crossing time is ill-defined."""


def motion_latencies_s(t_s: np.ndarray, head: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """Latencies [s] of one axis: head (k,), camera (k,) angles [rad] sampled at t_s (k,) (uniform)."""
    dt = float(t_s[1] - t_s[0])
    window = max(2, int(round(MAX_LATENCY_S / dt)))
    v_cam = np.gradient(camera, dt)
    moving = np.flatnonzero(np.abs(v_cam) > math.radians(MOVING_DEG_S))
    out = []
    for k in moving:
        j0 = max(0, k - window)
        seg = head[j0:k + 1] - camera[k]
        direction = np.sign(v_cam[k])
        # a crossing j -> j+1 of the camera's angle by the head, moving the camera's way
        crossing = np.flatnonzero((np.sign(seg[:-1]) != np.sign(seg[1:])) & (np.sign(np.diff(seg)) == direction))
        if crossing.size == 0:
            continue
        j = crossing[-1]
        frac = seg[j] / (seg[j] - seg[j + 1])
        out.append((k - (j0 + j + frac)) * dt)
    return np.array(out)


def summarize_camera_head(t_s: np.ndarray, head_rad: np.ndarray, camera_rad: np.ndarray,
                          target_velocity_rad_s: np.ndarray, error_deg: np.ndarray, following: np.ndarray,
                          enabled: np.ndarray) -> dict:
    """The report's camera_head_* figures: head_rad, camera_rad, target_velocity_rad_s (k, 3) pan/tilt/roll of the
    head's angles, the measured camera head and the velocity of the trajectory sent to the drives, error_deg (k,) (NaN where no head was
    known), following (k,) bool, enabled (k,) bool: the drives were enabled (the target is theirs). The velocity and acceleration maxima are the trajectory's (the measured angles
    are sampled at the head's CAN cycle and quantised: their second difference is noise)."""
    lat = np.concatenate([motion_latencies_s(t_s, head_rad[:, i], camera_rad[:, i]) for i in (0, 1)])
    err = error_deg[following & np.isfinite(error_deg)]
    dt = float(t_s[1] - t_s[0])
    both = enabled[1:] & enabled[:-1]
    v = target_velocity_rad_s[1:][both]
    a = (np.diff(target_velocity_rad_s, axis=0) / dt)[both]
    v = v if v.size else np.zeros((1, 3))
    a = a if a.size else np.zeros((1, 3))
    pct = (lambda q: round(float(np.percentile(lat, q)) * 1e3, 2)) if lat.size else (lambda q: None)
    return {
        "camera_head_error_deg_rms": round(float(np.sqrt(np.mean(err ** 2))), 3) if err.size else None,
        "camera_head_error_deg_max": round(float(err.max()), 3) if err.size else None,
        "camera_head_latency_ms_p50": pct(50),
        "camera_head_latency_ms_p99": pct(99),
        "camera_head_latency_samples": int(lat.size),
        "camera_head_target_velocity_max_deg_s": [round(float(x), 1) for x in np.degrees(np.abs(v).max(axis=0))],
        "camera_head_target_acceleration_max_deg_s2": [round(float(x), 0) for x in np.degrees(np.abs(a).max(axis=0))],
        "camera_head_following_s": round(float(following.sum()) * dt, 3),
        "camera_head_enabled_s": round(float(enabled.sum()) * dt, 3),
    }
