"""Is a slave home pose usable by configuration control? Checked at load, before anything moves.

Configuration control needs the 7x7 augmented Jacobian of x_E = [pose, psi] to be well conditioned at the
pose the arm starts from, and the elbow swivel angle psi to be defined there. A home pose is refused when

- the elbow E lies within swivel.singular_distance_m of the line shoulder-wrist (the arm stretched or folded:
  psi is undefined), or the wrist within it of the reference line through S, or
- sigma_min of the augmented Jacobian is below configuration_control.singular_value_threshold (the same
  bound below which the IK starts damping its steps: a pose below it is one the IK would not settle in).

The default home pose (no robot.home_q_rad) is the middle of every joint range, which on common arms is the
straight, singular pose: the message then proposes a concrete home_q_rad that passes.
"""

from __future__ import annotations

import numpy as np

from teleop.controllers.slave_kinematics import SlaveKinematics


def default_home_q(q_min: np.ndarray, q_max: np.ndarray) -> np.ndarray:
    """The home pose without robot.home_q_rad: the middle of every joint range (as SlavePipeline.home_q)."""
    return 0.5 * (np.asarray(q_min, dtype=float) + np.asarray(q_max, dtype=float))


def singularity_margins(kin: SlaveKinematics, q: np.ndarray) -> tuple[float, float]:
    """(sigma_min of the augmented Jacobian [mixed units, as the IK uses it], swivel distance [m]) at q."""
    state = kin.evaluate(np.asarray(q, dtype=float))
    return float(np.linalg.svd(state.jacobian, compute_uv=False)[-1]), float(state.swivel_distance_m)


def home_pose_problem(kin: SlaveKinematics, q: np.ndarray, sigma_threshold: float) -> str | None:
    """Why q is singular for configuration control, or None when both margins hold."""
    sigma, distance = singularity_margins(kin, q)
    if distance < kin.singular_distance_m:
        return (f"the elbow (or wrist) is {1e3 * distance:.1f} mm from its singular line (psi undefined; "
                f"needs >= {1e3 * kin.singular_distance_m:g} mm, swivel.singular_distance_m)")
    if sigma < sigma_threshold:
        return (f"sigma_min of the augmented Jacobian is {sigma:.3g} (needs >= {sigma_threshold:g}, "
                "configuration_control.singular_value_threshold)")
    return None


SUGGESTION_SAMPLES = 400  # random poses tried when no single-joint move helps


def suggest_home_q(kin: SlaveKinematics, q: np.ndarray, sigma_threshold: float) -> np.ndarray | None:
    """A nearby non-singular pose, or None when none is found. First q with one joint moved by 1/8 or 1/4 of its
    range (the candidate with the largest sigma_min); failing that (a straight arm is singular at the shoulder,
    the elbow and the wrist at once), the nearest of SUGGESTION_SAMPLES poses drawn within a quarter range of q
    (a fixed seed: the same config gets the same suggestion) whose margins are twice the bounds."""
    q = np.asarray(q, dtype=float)
    span = kin.q_max - kin.q_min

    def passes(trial, factor):
        sigma, distance = singularity_margins(kin, trial)
        return distance >= factor * kin.singular_distance_m and sigma >= factor * sigma_threshold, sigma

    best, best_sigma = None, -1.0
    for i in range(q.size):
        for fraction in (0.125, -0.125, 0.25, -0.25):
            trial = q.copy()
            trial[i] = np.clip(q[i] + fraction * span[i], kin.q_min[i], kin.q_max[i])
            ok, sigma = passes(trial, 2.0)
            if ok and sigma > best_sigma:
                best, best_sigma = trial, sigma
    if best is not None:
        return best
    rng = np.random.default_rng(0)
    trials = np.clip(q + rng.uniform(-0.25, 0.25, size=(SUGGESTION_SAMPLES, q.size)) * span, kin.q_min, kin.q_max)
    for trial in trials[np.argsort(np.linalg.norm((trials - q) / span, axis=1))]:
        if passes(trial, 2.0)[0]:
            return trial
    return None
