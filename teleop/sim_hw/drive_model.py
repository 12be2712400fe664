"""The drive behind each simulated joint: amplifier current loop, motor and harmonic drive, joint friction.

Per joint i (JointSpec):
- the current command is saturated at +-current_limit_a, then the current loop follows it as a first-order lag
  of bandwidth f (2.5 kHz: time constant tau = 1 / (2 pi f) = 63.7 us), discretised exactly for a command held
  over the sub-step: i+ = u + (i - u) a, a = exp(-dt / tau);
- the torque applied over a sub-step is torque_per_amp_nm = N eta kt times the exact MEAN of the lagging
  current over that sub-step, u + (i - u) (tau / dt) (1 - a), so the impulse the drive delivers is exact
  whatever dt (the reported motor torque is N eta kt times the current at the end of the step);
- the reflected rotor inertia N^2 J_rotor is part of the plant's mass matrix (Pinocchio armature);
- joint-side friction, Coulomb F_c and viscous b, as a stick-slip law at the velocity level:

      tau_f = -sign(dq) * min(F_c + b |dq|, (I / dt) |dq|)

  with I the joint's inertia floor (normally N^2 J_rotor: a lower bound of the inertia the joint sees, since
  M(q) >= diag(N^2 J_rotor)). Sliding, it is the full F_c + b |dq|; near rest it is the torque that stops
  the rotor within one sub-step, so friction never reverses a velocity, does not chatter, and cannot add
  kinetic energy: with C = diag(tau_f / -dq) <= I / dt, the velocity map dq -> dq - dt M^-1 C dq is a
  contraction in the M-norm. Equivalently a Coulomb law regularised linearly below the velocity scale
  v_s = F_c dt / I (3.9e-4 rad/s for the slave's shoulder at 100 us). Under a steady torque tau below F_c a
  joint creeps at most at dt tau / I (1.6e-4 rad/s for the shoulder holding 0.5 N m).

Real-time safe after construction: the hot-loop methods write into arrays given to them. The friction law's
arithmetic is in C (teleop/sim_hw/_substep.c), which the plant's sub-step loop calls directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from teleop.controllers.robot_spec import JointSpec
from teleop.sim_hw import _substep

CURRENT_LOOP_BANDWIDTH_HZ = 2500.0


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class DriveModel:
    """The n drives of a robot: current loop lag + torque constant + friction, vectors of shape (n,).

    joints: the configured joints; inertia_floor_kg_m2: per joint, a lower bound of the inertia the joint
    sees (> 0 where the joint has friction; see the module docstring); friction: False leaves it out;
    current_loop_bandwidth_hz: f of the lag.
    """

    def __init__(
        self,
        joints: Sequence[JointSpec],
        inertia_floor_kg_m2: np.ndarray,
        *,
        friction: bool = True,
        current_loop_bandwidth_hz: float = CURRENT_LOOP_BANDWIDTH_HZ,
    ):
        if not (current_loop_bandwidth_hz > 0 and math.isfinite(current_loop_bandwidth_hz)):
            raise ValueError(f"current_loop_bandwidth_hz must be > 0, got {current_loop_bandwidth_hz}")
        n = len(joints)
        floor = np.array(inertia_floor_kg_m2, dtype=float).reshape(-1)
        if floor.shape != (n,):
            raise ValueError(f"inertia_floor_kg_m2 must have shape ({n},), got {floor.shape}")
        self.n = n
        self.time_constant_s = 1.0 / (2.0 * math.pi * current_loop_bandwidth_hz)
        self.torque_per_amp_nm = _ro(np.array([j.torque_per_amp_nm for j in joints], dtype=float))
        self.current_limit_a = _ro(np.array([j.current_limit_a for j in joints], dtype=float))
        coulomb = np.array([j.coulomb_friction_nm for j in joints], dtype=float)
        viscous = np.array([j.viscous_friction_nm_s_per_rad for j in joints], dtype=float)
        if not friction:
            coulomb[:] = 0.0
            viscous[:] = 0.0
        rubbing = (coulomb > 0) | (viscous > 0)
        if np.any(rubbing & ~(floor > 0)):
            bad = [j.name for j, r, f in zip(joints, rubbing, floor) if r and not f > 0]
            raise ValueError(f"joints {bad} have friction but no positive inertia floor (the stick-slip law needs one)")
        self.coulomb_nm = _ro(coulomb)
        self.viscous_nm_s_per_rad = _ro(viscous)
        self.inertia_floor_kg_m2 = _ro(floor)
        self.has_friction = bool(np.any(rubbing))
        self._dt = None
        # hot-loop gains and buffers: -(I/dt - b') dq (then clipped to +-F_c) and -b' dq
        # the friction law's gains for the compiled sub-step (_substep.c): [-(I/dt - b'), -b', F_c], (3n,)
        self.friction_gains = np.zeros(3 * n)
        self._stick_gain = self.friction_gains[:n]
        self._viscous_gain = self.friction_gains[n:2 * n]
        self.friction_gains[2 * n:] = coulomb

    # --- current loop --------------------------------------------------------------------------------------

    def lag_factors(self, dt: float, substeps: int) -> tuple[np.ndarray, float]:
        """The lag over sub-steps of dt [s]: ((tau/dt)(1 - a) a^k for k = 0..substeps-1, shape (substeps, 1),
        a^substeps), a = exp(-dt/tau); the first turns the start error into each sub-step's mean error."""
        a = math.exp(-dt / self.time_constant_s)
        mean_gain = (self.time_constant_s / dt) * (1.0 - a)
        column = (mean_gain * a ** np.arange(substeps, dtype=float)).reshape(substeps, 1)
        column.setflags(write=False)
        return column, a**substeps

    def current_profile(self, current_a: np.ndarray, command_a: np.ndarray, mean_factors, end_factor: float,
                        torque_rows: np.ndarray) -> None:
        """Fill torque_rows (substeps, n) with the motor torque [N m] applied over each sub-step and advance
        current_a [A] (n,, float64, in place) from the step's start to its end. command_a (n,) [A]: held over
        the step, saturated here at the current limit; the factors from lag_factors. One call of
        _substep.drive_rows instead of eight small numpy calls."""
        _substep.drive_rows(current_a, command_a, self.current_limit_a, self.torque_per_amp_nm, mean_factors,
                            end_factor, torque_rows)

    # --- friction ------------------------------------------------------------------------------------------

    def prepare_friction(self, dt: float) -> None:
        """Set the friction law's dt-dependent gains for sub-steps of dt [s] (cheap when dt is unchanged)."""
        if dt == self._dt:
            return
        cap = self.inertia_floor_kg_m2 / dt  # I / dt [N m s/rad]: the torque that stops the rotor in one sub-step
        viscous = np.minimum(self.viscous_nm_s_per_rad, cap)
        self._stick_gain[:] = -(cap - viscous)
        self._viscous_gain[:] = -viscous
        self._dt = dt

    def add_friction(self, dq: np.ndarray, tau: np.ndarray) -> None:
        """tau += friction torque [N m] at joint velocity dq [rad/s] (n,), for the dt of prepare_friction.

        -b' dq - clip((I/dt - b') dq, +-F_c) with b' = min(b, I/dt): the law of the module docstring, computed
        in C (_substep.c) from friction_gains; the plant's sub-step adds it in the same call as its update."""
        _substep.add_friction(dq, tau, self.friction_gains)

    def friction_torque(self, dq: np.ndarray, dt: float) -> np.ndarray:
        """The friction torque [N m] (n,) at velocity dq [rad/s] for sub-steps of dt [s] (a new array)."""
        self.prepare_friction(dt)
        tau = np.zeros(self.n)
        self.add_friction(np.asarray(dq, dtype=float), tau)
        return tau
