"""Configuration control (Sec. 3.1): position-level inverse kinematics of the extended task x_E = [y, psi].

The 7x7 augmented Jacobian J = [J_tool; dpsi/dq] makes the redundant arm square, so Newton's method on

    e(q) = [p_target - p(q),  rotvec(Q_target * Q(q)^-1),  wrap(psi_target - psi(q))]      (7,), world frame

has a unique local answer: the same target gives the same q whatever the history (the self-motion is
repeatable, which is why the paper uses configuration control rather than the pseudoinverse). Each iteration
takes the damped least-squares step

    dq = J^T (J J^T + lambda^2 I)^-1 e,        lambda^2 = damping_max^2 (1 - r^2) + |e|^2

- the first term grows as r = sigma_min(J) / singular_value_threshold or r = swivel distance /
  singular_distance_m falls below 1 (it is zero above). Near a swivel singularity the psi row and its error
  are also scaled by that r, so psi, undefined at the singularity, is released smoothly instead of whipping
  the elbow around;
- the second, Levenberg-Marquardt term (Sugihara, IEEE T-RO 2011) lets an unreachable target settle at the
  stretched arm instead of jumping across it. It vanishes at the solution, so the solution and Newton's
  quadratic convergence are unchanged;
- where lambda^2 is negligible against sigma_min^2 the plain Newton step dq = J^-1 e is taken.
The step is then scaled so that no joint moves more than max_step_rad, and q is clamped to the configured
joint limits, so an iteration never walks through one.

sigma_min is bounded from below by 1 / ||J^-1||_F (within a factor sqrt(7)) from the inverse that the Newton
step needs anyway; only when that bound is below the threshold is the exact sigma_min computed (SVD).
The 7x7 inverse and the damped solve use Eigen's LU / Cholesky through eigenpy (Pinocchio's own binding
layer): numpy.linalg costs twice as much on matrices this small.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from eigenpy import LLT, PartialPivLU  # Eigen's small dense solvers, shipped with Pinocchio

from teleop.controllers import quaternion as quat
from teleop.controllers.slave_kinematics import TASK_DIM, SlaveKinematics, SlaveState
from teleop.controllers.slave_params import ConfigurationControlParams
from teleop.controllers.swivel import wrap_angle
from teleop.controllers.vector_ops import clip, count_nonzero
from teleop.errors import UnsafeCommand

# the plain Newton step J^-1 e is taken when lambda^2 <= this * sigma_min^2 (relative change of the step)
_NEWTON_RATIO = 1e-4


class IKResult(NamedTuple):
    """Outcome of `step` or `solve`. The errors are those at the last configuration evaluated: the returned
    q when `converged`, otherwise the configuration the last step started from (no FK pass is spent on the
    returned q just to report its error)."""

    q: np.ndarray  # (7,) joint positions [rad], inside the configured limits
    converged: bool  # the returned q meets both tolerances
    iterations: int  # Newton iterations (one FK pass each)
    position_error_m: float  # |p_target - p|
    orientation_error_rad: float  # angle of Q_target * Q^-1
    psi_error_rad: float  # wrap(psi_target - psi), signed
    damping: float  # lambda of the last step [1]; 0 when no step was taken or it was undamped
    joint_limited: bool  # the last step was clamped at a joint limit
    jacobian: np.ndarray  # (7, 7) augmented Jacobian at the last configuration evaluated (unscaled copy)


class ConfigurationControl:
    """Position-level IK of x_E = [p, orientation, psi] for one slave. Stateless between calls: pass the
    previous solution back in as the warm start. Real-time safe (no I/O, small allocations only)."""

    def __init__(self, kinematics: SlaveKinematics, params: ConfigurationControlParams):
        self.kinematics = kinematics
        self.params = params
        self._q_min = kinematics.q_min
        self._q_max = kinematics.q_max
        self._damping_max_sq = params.damping_max * params.damping_max
        self._sigma_threshold = params.singular_value_threshold
        self._swivel_threshold = kinematics.singular_distance_m
        self._max_step = params.max_step_rad
        # scratch: one LU decomposition, recomputed by each Newton step (compute), not built anew: the same Eigen
        # factorisation for less than half the call's cost
        self._lu = PartialPivLU(TASK_DIM)

    def step(self, q_previous: np.ndarray, p_target: np.ndarray, q_target: np.ndarray, psi_target: float) -> IKResult:
        """At most `iterations_per_cycle` Newton iterations from the previous solution, for the 1 kHz loop.

        q_previous (7,) [rad]; p_target (3,) [m] and q_target (4,) [w, x, y, z] of the tool, world frame;
        psi_target [rad].
        """
        p = self.params
        return self._iterate(q_previous, p_target, q_target, psi_target, p.iterations_per_cycle, p.tolerance_m, p.tolerance_rad)

    def solve(
        self,
        q_start: np.ndarray,
        p_target: np.ndarray,
        q_target: np.ndarray,
        psi_target: float,
        *,
        max_iterations: int = 100,
        tolerance_m: float | None = None,
        tolerance_rad: float | None = None,
    ) -> IKResult:
        """Newton iterations until both tolerances hold (default: the configured ones) or max_iterations,
        for start-up, tests and offline use. Same arguments as `step`."""
        tol_m = self.params.tolerance_m if tolerance_m is None else tolerance_m
        tol_rad = self.params.tolerance_rad if tolerance_rad is None else tolerance_rad
        return self._iterate(q_start, p_target, q_target, psi_target, max_iterations, tol_m, tol_rad)

    def task_error(self, state: SlaveState, p_target, q_target, psi_target: float) -> np.ndarray:
        """e = [p_t - p, rotvec(Q_t * Q^-1), wrap(psi_t - psi)], shape (7,), world frame, [m] and [rad]."""
        dx, dy, dz = (np.asarray(p_target, dtype=float) - state.p_world_tool).tolist()
        rx, ry, rz = quat.error_vector(np.asarray(q_target, dtype=float), state.q_world_tool).tolist()
        return np.array((dx, dy, dz, rx, ry, rz, wrap_angle(psi_target - state.psi)))

    def newton_step(self, jacobian: np.ndarray, error, swivel_distance_m: float) -> tuple[np.ndarray, float]:
        """(dq (7,) [rad] before the step limit, lambda) of one damped Newton step.

        jacobian: the (7, 7) augmented Jacobian (near a swivel singularity a copy with its psi row scaled is used);
        error: the task error (7,) [m, rad]; swivel_distance_m: distance to the nearer swivel singularity.
        """
        jac = jacobian
        e0, e1, e2, e3, e4, e5, e6 = error
        lam_sq = 0.0
        r = swivel_distance_m / self._swivel_threshold
        if r < 1.0:
            jac = jac.copy()  # the caller's Jacobian stays unscaled
            jac[6] *= r
            e6 *= r
            lam_sq = self._damping_max_sq * (1.0 - r * r)
        # Levenberg-Marquardt term |e|^2: vanishes at the solution, keeps far or unreachable targets from
        # making the iteration jump to and fro across a boundary singularity
        e_sq = e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3 + e4 * e4 + e5 * e5 + e6 * e6
        e = np.array((e0, e1, e2, e3, e4, e5, e6))
        lu = self._lu
        lu.compute(jac)
        jac_inv = lu.inverse()
        frob_sq = float(np.vdot(jac_inv, jac_inv))
        # sigma_min >= 1 / ||J^-1||_F; a singular J gives inf or nan here
        sigma_low = 1.0 / math.sqrt(frob_sq) if 0.0 < frob_sq < math.inf else 0.0
        if not sigma_low >= self._sigma_threshold:
            sigma = float(np.linalg.svd(jac, compute_uv=False)[-1])
            r = sigma / self._sigma_threshold
            if r < 1.0:
                lam_sq = max(lam_sq, self._damping_max_sq * (1.0 - r * r))
                if lam_sq == 0.0:  # damping_max = 0 at a (nearly) singular J: minimum-norm least squares
                    return np.linalg.lstsq(jac, e, rcond=None)[0], 0.0
        lam_sq += e_sq
        if lam_sq <= _NEWTON_RATIO * sigma_low * sigma_low:  # damping changes no component by more than this
            return jac_inv.dot(e), math.sqrt(lam_sq)
        jjt = np.dot(jac, jac.T)
        jjt.ravel()[:: TASK_DIM + 1] += lam_sq  # + lambda^2 I; positive definite since lambda > 0
        return np.dot(LLT(jjt).solve(e), jac), math.sqrt(lam_sq)  # J^T y as y J

    def _iterate(self, q0, p_target, q_target, psi_target, max_iterations, tol_m, tol_rad) -> IKResult:
        # arrays or sequences of floats (the pipeline's impedance gives tuples: no floats(), whose except costs)
        px, py, pz = p_target.tolist() if isinstance(p_target, np.ndarray) else p_target
        qw, qx, qy, qz = q_target.tolist() if isinstance(q_target, np.ndarray) else q_target
        psi_t = float(psi_target)
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        if not (math.isfinite(px + py + pz + psi_t + norm) and norm > 1e-9):
            raise UnsafeCommand(
                f"configuration control target must be finite with a non-zero quaternion; got p = {p_target!r}, "
                f"Q = {q_target!r}, psi = {psi_target!r}"
            )
        tw, tx, ty, tz = qw / norm, qx / norm, qy / norm, qz / norm  # floats: the error below stays on floats
        evaluate = self.kinematics.evaluate_floats
        hamilton, rotation_vector_of = quat.hamilton, quat.rotation_vector_of
        newton_step = self.newton_step
        q_min, q_max, max_step = self._q_min, self._q_max, self._max_step
        q = clip(np.asarray(q0, dtype=float), q_min, q_max)
        q_free = q

        converged = False
        lam = e_p = e_r = e_psi = 0.0
        iterations = 0
        jac_evaluated = None
        while iterations < max_iterations:
            iterations += 1
            (x, y, z), (bw, bx, by, bz), psi, jac, elbow_offset, wrist_offset = evaluate(q)
            jac_evaluated = jac  # fresh from evaluate; newton_step does not change it
            ex, ey, ez = px - x, py - y, pz - z
            rx, ry, rz = rotation_vector_of(*hamilton(tw, tx, ty, tz, bw, -bx, -by, -bz))  # error_vector
            e_psi = wrap_angle(psi_t - psi)
            e_p = math.sqrt(ex * ex + ey * ey + ez * ez)
            e_r = math.sqrt(rx * rx + ry * ry + rz * rz)
            if e_p <= tol_m and e_r <= tol_rad and abs(e_psi) <= tol_rad:
                converged = True
                lam = 0.0
                q_free = q
                break
            dq, lam = newton_step(jac, (ex, ey, ez, rx, ry, rz, e_psi), min(elbow_offset, wrist_offset))
            largest = max(map(abs, dq.tolist()))
            if largest > max_step:
                dq *= max_step / largest
            q_free = q + dq
            q = clip(q_free, q_min, q_max)
        limited = q_free is not q and count_nonzero(q != q_free) > 0
        return IKResult(q, converged, iterations, e_p, e_r, e_psi, lam, limited, jac_evaluated)
