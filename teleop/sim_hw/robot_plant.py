"""A simulated robot: Pinocchio forward dynamics (ABA) of its links and drives, stepped at the sub-step rate.

`RobotPlant.step(current_command_a, substeps, dt_substep, external)` holds the current command over the
sub-steps (10 x 100 us per 1 ms control cycle) and advances, per sub-step:

1. the external wrench: `external(p, R, v, w, dt) -> (6,)` is called with the kinematics of the configured
   frame (origin p (3,) [m], rotation R (3, 3), origin velocity v (3,) [m/s], angular velocity w (3,) [rad/s],
   all in the world frame = the robot's base frame, i.e. LOCAL_WORLD_ALIGNED) and returns the wrench
   [fx, fy, fz, mx, my, mz] [N, N m] applied ON the robot at that frame's origin, world frame; it reaches the
   joints as J^T wrench (None for no wrench at all skips that product). An environment passes its bound
   method, e.g. `environment.wrench_on_tool`; an object with a method `wrench_on_tool` is accepted too. It is
   called exactly once per sub-step, in time order, with the state at the start of the sub-step, so it may
   advance its own state by dt (with hold_external: once per step, dt the whole step, its J^T wrench held).
   p, R, v, w are the plant's buffers, valid during the call: copy what is kept. With log_external each
   sub-step's wrench and R are kept for a sensor model (external_log). An environment whose
   `contact_models()` is not None (the compiled sponge, cone and screw, teleop.sim_hw.environment_compiled) is
   not called: one compiled call per sub-step takes the twist, evaluates those models, adds J^T wrench and logs.
   The controllers' h (tool on environment) is minus this wrench;
2. the joint torque: drive torque (current lag, see drive_model) + friction + end stops + J^T wrench;
3. ABA on the plant's own copy of the model, whose armature is the reflected rotor inertia N^2 J_rotor;
4. semi-implicit (symplectic) Euler: dq += dt ddq, then q += dt dq (with the next sub-step's friction, one call
   of the compiled teleop/sim_hw/_substep.c). Stiff contact is stable while
   omega dt < 2 for the stiffest mode (1e5 N/m at the slave's tool is omega dt ~ 0.03 at 10 kHz).

End stops (PlantParams.end_stops): a mechanical stop end_stop_margin_rad beyond each configured joint limit, a
unilateral spring-damper (it pushes, never pulls). Its stiffness is the configured one, capped per joint so
that sqrt(k / I) dt <= 0.5 with I the joint's inertia floor, damping 2 zeta sqrt(k I). A stop is evaluated,
for a control step, on the joints that could reach it within the step (closer than
|dq| T + ARMING_DISTANCE_RAD at the step's start), which keeps it out of the hot loop otherwise.

The encoder readings (int32 counts, teleop.drivers.encoder_codec) of the state after a step, and the angles
decoded from them by multi-turn unwrapping, are computed when first asked for after that step.

A pure stepping object: no I/O, no clocks; bit-for-bit repeatable for the same inputs. Not thread-safe.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from teleop.controllers.robot_model import RobotModel
from teleop.drivers.encoder_codec import EncoderCodec, MultiTurnDecoder
from teleop.errors import SimulationError, UnsafeCommand
from teleop.schema import spec, validate_instance
from teleop.sim_hw import _substep
from teleop.sim_hw.drive_model import CURRENT_LOOP_BANDWIDTH_HZ, DriveModel

# A stop is armed when a joint is closer to it than |dq| T + this at the start of a control step: a joint would
# need > 1e5 rad/s^2 to cross it unseen within a 1 ms step.
ARMING_DISTANCE_RAD = 0.05
# Joints without a rotor inertia take this fraction of their effective inertia 1 / (M^-1)_ii at the initial
# configuration as inertia floor (an estimate, not a bound: give every rubbing joint a rotor inertia).
INERTIA_FLOOR_FRACTION = 0.5

# (p (3,), R (3, 3), v (3,), w (3,), dt [s]) -> wrench on the robot (6,) or None, world frame, at the frame origin
ExternalWrench = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float], "np.ndarray | None"]


@dataclass(frozen=True, kw_only=True)
class PlantParams:
    """Simulation options of a robot plant."""

    current_loop_bandwidth_hz: float = spec(CURRENT_LOOP_BANDWIDTH_HZ, gt=0, doc="first-order current-loop lag")
    friction: bool = spec(True, doc="joint Coulomb + viscous friction of the joint specs")
    end_stops: bool = spec(True, doc="mechanical end stops beyond the configured joint limits")
    end_stop_margin_rad: float = spec(0.05, ge=0, doc="distance of each stop beyond its configured limit")
    end_stop_stiffness_nm_per_rad: float = spec(2.0e4, gt=0, doc="capped per joint for stability")
    end_stop_damping_ratio: float = spec(0.5, ge=0, le=2)

    def __post_init__(self):
        validate_instance(self)


class RobotPlant:
    """Forward dynamics of one robot and its drives (see the module docstring).

    robot: the RobotModel (read only: the plant copies its Pinocchio model); q0, dq0: initial state [rad],
    [rad/s] (n,); wrench_frame: the role of the frame the external wrench acts at ('tool', 'handle', ...),
    None for none; encoder_offset_counts: each encoder's reading at q = 0 (n,) (default 0); payload:
    (frame role, mass [kg], isotropic inertia about the frame origin [kg m^2]) rigidly added to that body.
    """

    def __init__(
        self,
        robot: RobotModel,
        q0: Sequence[float],
        dq0: Sequence[float] | None = None,
        *,
        wrench_frame: str | None = None,
        params: PlantParams = PlantParams(),
        encoder_offset_counts: Sequence[int] | None = None,
        payload: tuple[str, float, float] | None = None,
    ):
        self.params = params
        self.joints = tuple(robot.joints)
        self.n = n = len(self.joints)
        self.model = pin.Model(robot.model)
        self.model.armature = np.array([j.gear_ratio**2 * j.rotor_inertia_kg_m2 for j in self.joints])
        if payload is not None:
            # a rigid payload at a frame's origin (e.g. the operator's hand gripping the handle): its mass [kg]
            # and isotropic rotational inertia [kg m^2] join the body that carries the frame
            role, mass, inertia = payload
            frame = self.model.frames[robot.frame_id(role)]
            self.model.inertias[frame.parentJoint] = self.model.inertias[frame.parentJoint] + pin.Inertia(
                mass, frame.placement.translation, np.eye(3) * inertia)
        self.data = self.model.createData()
        try:
            self.frame_id = robot.frame_id(wrench_frame) if wrench_frame is not None else None
        except KeyError:
            raise ValueError(f"wrench_frame {wrench_frame!r} is not a frame role of this robot") from None
        q0 = self._vector(q0, "q0")

        minv_diag = np.diag(pin.computeMinverse(self.model, self.data, q0)).copy()
        armature = np.array(self.model.armature)
        self.inertia_floor_kg_m2 = np.where(armature > 0, armature, INERTIA_FLOOR_FRACTION / minv_diag)
        self.inertia_floor_kg_m2.setflags(write=False)
        self.drive = DriveModel(
            self.joints,
            self.inertia_floor_kg_m2,
            friction=params.friction,
            current_loop_bandwidth_hz=params.current_loop_bandwidth_hz,
        )
        limits = robot.limits
        self.stop_min_rad = np.array(limits.position_min_rad) - params.end_stop_margin_rad
        self.stop_max_rad = np.array(limits.position_max_rad) + params.end_stop_margin_rad
        self._stop_min, self._stop_max = self.stop_min_rad.tolist(), self.stop_max_rad.tolist()
        self._stop_dt = None
        self._stop_k = np.zeros(n)
        self._stop_d = np.zeros(n)

        self.encoder = EncoderCodec.from_joints(self.joints, encoder_offset_counts)

        # state and hot-loop buffers (reused every step)
        self._state = np.zeros(2 * n)  # [q, dq]: one array so that one dot product checks both are finite
        self._q, self._dq = self._state[:n], self._state[n:]
        self._current_a = np.zeros(n)
        self._twist = np.zeros(6)
        self._v_world, self._w_world = self._twist[:3], self._twist[3:]
        self._rows = np.zeros((0, n))
        self._log = (np.zeros((0, 6)), np.zeros((0, 3, 3)))  # external_log
        self._steps: list[tuple[np.ndarray, np.ndarray | None]] = []  # (row, next row) of each sub-step
        self._lag_key = None
        self._lag = None
        if self.frame_id is not None:
            placement = self.data.oMf[self.frame_id]  # a reference into data: its arrays follow every update
            self._p_world, self._R_world = placement.translation, placement.rotation
        self.reset(q0, dq0)

    # --- state ---------------------------------------------------------------------------------------------

    def reset(self, q: Sequence[float], dq: Sequence[float] | None = None, current_a: Sequence[float] | None = None) -> None:
        """Set the state: joint angles q [rad], velocities dq [rad/s] (default 0), motor currents [A] (default 0)."""
        self._q[:] = self._vector(q, "q")
        self._dq[:] = 0.0 if dq is None else self._vector(dq, "dq")
        self._current_a[:] = 0.0 if current_a is None else self._vector(current_a, "current_a")
        self._last_wrench = None
        self._decoder = MultiTurnDecoder(self.encoder, self.encoder.encode(self._q))
        self._read_encoders()

    @property
    def q(self) -> np.ndarray:
        """True joint angles [rad] (n,) (a copy)."""
        return self._q.copy()

    @property
    def dq(self) -> np.ndarray:
        """True joint velocities [rad/s] (n,) (a copy)."""
        return self._dq.copy()

    @property
    def current_a(self) -> np.ndarray:
        """Actual motor currents [A] (n,), after the current-loop lag (a copy)."""
        return self._current_a.copy()

    @property
    def motor_torque_nm(self) -> np.ndarray:
        """Joint torque of the drives N eta kt i [N m] (n,) at the actual current (friction not included)."""
        return self._current_a * self.drive.torque_per_amp_nm

    @property
    def external_wrench(self) -> np.ndarray:
        """The wrench [N, N m] (6,) on the robot at the wrench frame, world frame, of the last sub-step (a copy)."""
        w = self._last_wrench
        return np.zeros(6) if w is None else np.array(w, dtype=float).reshape(6)

    @property
    def encoder_counts(self) -> np.ndarray:
        """Raw encoder readings (int32, (n,), wrapped at 32 bits) at the end of the last step (a copy)."""
        if self._counts is None:
            self._read_encoders()
        return self._counts.copy()

    @property
    def q_measured(self) -> np.ndarray:
        """Joint angles [rad] (n,) decoded (unwrapped) from the encoder readings of the last step (a copy)."""
        if self._counts is None:
            self._read_encoders()
        return self._q_measured.copy()

    def _read_encoders(self) -> None:
        # read when first asked for after a step: unwrapping holds while a joint moves < 2^31 counts between reads
        self._counts = self.encoder.encode(self._q)
        self._q_measured = self._decoder.update(self._counts)

    # --- stepping ------------------------------------------------------------------------------------------

    def step(
        self,
        current_command_a: np.ndarray,
        substeps: int,
        dt_substep: float,
        external: ExternalWrench | object | None = None,
        *,
        hold_external: bool = False,
        log_external: bool = False,
    ) -> None:
        """Advance substeps x dt_substep [s] with the current command [A] (n,) held (saturated at the limits).

        external: None, a callable (p, R, v, w, dt) -> wrench (6,) or None, or an object with `wrench_on_tool`
        of that signature; it needs a wrench_frame. hold_external: call it once, at the start of the step with
        dt = the whole step, and hold its joint torque J^T wrench over the sub-steps (for a slow external agent
        such as the operator's arm, whose wrench and Jacobian change nothing within a step); otherwise it is
        called every sub-step (contact), or, for an environment whose contact_models() is not None, its
        compiled models are evaluated in the fused sub-step instead. log_external: keep each sub-step's wrench
        and frame rotation (external_log), for a sensor model fed the whole step afterwards. Raises
        UnsafeCommand for a non-finite command and SimulationError if the state became non-finite (a diverging
        external model).
        """
        command = np.ascontiguousarray(current_command_a, dtype=float)
        if command.shape != (self.n,):
            raise ValueError(f"current_command_a must have shape ({self.n},), got {command.shape}")
        if not math.isfinite(float(command.dot(command))):
            raise UnsafeCommand(f"plant: non-finite current command {command.tolist()}")
        if not (isinstance(substeps, int) and self._lag_key == (substeps, dt_substep)):  # else checked, prepared
            self._prepare(substeps, dt_substep)
        dt = self._lag_key[1]
        wrench_fn = models = None
        if external is not None:
            if self.frame_id is None:
                raise ValueError("plant: an external wrench needs a wrench_frame at construction")
            wrench_fn = getattr(external, "wrench_on_tool", external)
            if not hold_external and hasattr(external, "contact_models"):
                models = external.contact_models()  # compiled: evaluated by the fused sub-step, no Python call

        drive = self.drive
        rows = self._active_rows
        drive.current_profile(self._current_a, command, *self._lag, rows)  # saturates the command
        armed = self._armed_stops(substeps * dt)

        model, data, q, dq, state = self.model, self.data, self._q, self._dq, self._state
        aba, convention = pin.aba, pin.Convention.WORLD  # the convention given: Pinocchio resolves it faster
        advance = _substep.advance
        gains = drive.friction_gains if drive.has_friction else None
        steps = self._steps
        if gains is not None:
            _substep.add_friction(dq, steps[0][0], gains)
        wrench = None
        if wrench_fn is not None and hold_external:
            J = self._frame_jacobian()
            wrench = wrench_fn(self._p_world, self._R_world, self._v_world, self._w_world, substeps * dt)
            if wrench is not None:
                np.add(rows, J.T.dot(wrench), rows)
            wrench_fn = None
        # each row: the torque of its sub-step: the drives' (current lag), plus friction at the sub-step's start
        # velocity, added by the previous sub-step's update (the first row's above), plus contact and stops
        if wrench_fn is None and models is None:  # nothing evaluated within the step: the bare loop
            if armed:
                for tau, tau_next in steps:
                    self._add_stop_torque(armed, tau)
                    advance(state, aba(model, data, q, dq, tau, convention), dt, tau_next, gains)
            else:
                for tau, tau_next in steps:  # dq += dt ddq; q += dt dq; tau_next += friction(dq)
                    advance(state, aba(model, data, q, dq, tau, convention), dt, tau_next, gains)
        else:
            wrench = self._substeps_with_external(wrench_fn, models, armed, substeps, dt, log_external)

        self._last_wrench = wrench  # as returned (copied when asked for)
        if not math.isfinite(float(self._state.dot(self._state))):
            raise SimulationError(
                f"plant: the state became non-finite (last external wrench {self.external_wrench.tolist()}); "
                "the external model or the command diverged"
            )
        self._counts = None

    def _substeps_with_external(self, wrench_fn, models, armed: list[int], substeps: int, dt: float,
                                log_external: bool):
        """step's sub-steps with the external wrench evaluated in each: the compiled contact models, or the
        Python callable wrench_fn; returns the last sub-step's wrench."""
        model, data, q, dq, state = self.model, self.data, self._q, self._dq, self._state
        aba, convention = pin.aba, pin.Convention.WORLD
        advance, add_jt_wrench = _substep.advance, _substep.add_jt_wrench
        gains = self.drive.friction_gains if self.drive.has_friction else None
        p, R, v, w = self._p_world, self._R_world, self._v_world, self._w_world
        jacobian, frame_id, lwa, twist = pin.computeFrameJacobian, self.frame_id, pin.LOCAL_WORLD_ALIGNED, self._twist
        single = self.n == 1  # Pinocchio hands the Jacobian of a 1-DoF robot back as shape (6,)
        log = self._external_log(substeps) if log_external else None
        wrench = None
        if models is not None:
            contact = _substep.contact_substep
            wrench_rows, rotation_rows = self._log_rows if log is not None else self._scratch_rows
        for i, (tau, tau_next) in enumerate(self._steps):
            if models is not None:
                J = jacobian(model, data, q, frame_id, lwa)  # (6, n), also updates the placement p, R
                if single:
                    J = J.reshape(6, 1)
                # twist = J dq, the environment's wrench, tau += J^T wrench, and the log: one call
                contact(models, J, dq, twist, p, R, tau, wrench_rows[i], rotation_rows[i])
            else:
                # _frame_jacobian inlined: a method call per sub-step would cost as much as the product
                J = jacobian(model, data, q, frame_id, lwa)  # (6, n), also updates the placement p, R
                if single:
                    J = J.reshape(6, 1)
                J.dot(dq, out=twist)  # v, w
                wrench = wrench_fn(p, R, v, w, dt)
                if wrench is not None:
                    try:
                        add_jt_wrench(tau, J, wrench)  # tau += J^T wrench
                    except (TypeError, ValueError):  # not a float64 array of 6: convert, or say what was wrong
                        wrench = self._wrench_array(wrench)
                        add_jt_wrench(tau, J, wrench)
                if log is not None:
                    log[0][i] = 0.0 if wrench is None else wrench
                    log[1][i] = R
            if armed:
                self._add_stop_torque(armed, tau)
            ddq = aba(model, data, q, dq, tau, convention)
            advance(state, ddq, dt, tau_next, gains)  # dq += dt ddq; q += dt dq; tau_next += friction(dq)
        return wrench_rows[-1] if models is not None else wrench

    def frame_motion(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p (3,), R (3, 3), v (3,), w (3,)) of the wrench frame at the current state, world frame (copies):
        what an external model is called with at the start of the next step."""
        if self.frame_id is None:
            raise ValueError("plant: frame_motion needs a wrench_frame at construction")
        self._frame_jacobian()
        return self._p_world.copy(), self._R_world.copy(), self._v_world.copy(), self._w_world.copy()

    @property
    def external_log(self) -> tuple[np.ndarray, np.ndarray]:
        """(wrenches (S, 6) [N, N m], rotations (S, 3, 3)) of the sub-steps of the last step run with
        log_external: each sub-step's external wrench (world frame, at the frame origin; zero for None) and the
        frame's rotation R_world_frame it was computed at. Views, overwritten by the next logged step."""
        return self._log

    def _external_log(self, substeps: int) -> tuple[np.ndarray, np.ndarray]:
        if self._log[0].shape[0] != substeps:
            self._log = (np.zeros((substeps, 6)), np.tile(np.eye(3), (substeps, 1, 1)))
            self._log_rows = (list(self._log[0]), list(self._log[1]))  # each sub-step's rows, for the fused call
        return self._log

    @staticmethod
    def _wrench_array(wrench) -> np.ndarray:
        a = np.ascontiguousarray(wrench, dtype=float)
        if a.shape != (6,):
            raise ValueError(f"plant: the external wrench must be 6 numbers [fx, fy, fz, mx, my, mz], got {wrench!r}")
        return a

    def _frame_jacobian(self) -> np.ndarray:
        """The wrench frame's Jacobian (6, n) at the current q (LOCAL_WORLD_ALIGNED); updates the placement
        buffers p, R and the twist buffers v, w."""
        J = pin.computeFrameJacobian(self.model, self.data, self._q, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        if self.n == 1:  # Pinocchio hands the Jacobian of a 1-DoF robot back as shape (6,)
            J = J.reshape(6, 1)
        J.dot(self._dq, out=self._twist)
        return J

    # --- internals -----------------------------------------------------------------------------------------

    def _vector(self, x, name: str) -> np.ndarray:
        a = np.array(x, dtype=float).reshape(-1)
        if a.shape != (self.n,) or not np.isfinite(a).all():
            raise ValueError(f"{name} must be {self.n} finite numbers, got {np.asarray(x).tolist()}")
        return a

    def _prepare(self, substeps: int, dt_substep: float) -> None:
        """Check substeps and dt_substep [s]; buffers and dt-dependent coefficients, rebuilt only when they change."""
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        dt = float(dt_substep)
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt_substep must be > 0 [s], got {dt_substep!r}")
        if self._lag_key == (substeps, dt):
            return
        if self._rows.shape[0] < substeps:
            self._rows = np.zeros((substeps, self.n))
        self._active_rows = self._rows[:substeps]
        rows = list(self._active_rows)
        self._steps = list(zip(rows, rows[1:] + [None]))  # the last sub-step has no next one to add friction to
        scratch = np.zeros(6)  # the fused contact sub-step's wrench when nothing is logged (the last one is kept)
        self._scratch_rows = ([scratch] * substeps, [None] * substeps)
        self._lag = self.drive.lag_factors(dt, substeps)
        self._lag_key = (substeps, dt)
        self.drive.prepare_friction(dt)
        self._prepare_stops(dt)

    def _prepare_stops(self, dt: float) -> None:
        if self._stop_dt == dt:
            return
        p = self.params
        inertia = self.inertia_floor_kg_m2
        self._stop_k[:] = np.minimum(p.end_stop_stiffness_nm_per_rad, inertia * (0.5 / dt) ** 2)
        self._stop_d[:] = 2.0 * p.end_stop_damping_ratio * np.sqrt(self._stop_k * inertia)
        self._stop_dt = dt

    def _armed_stops(self, horizon_s: float) -> list[int]:
        """Joints that could reach their end stop within horizon_s [s] (see ARMING_DISTANCE_RAD)."""
        if not self.params.end_stops:
            return []
        armed = []
        for i, (qi, vi, lo, hi) in enumerate(zip(self._q.tolist(), self._dq.tolist(), self._stop_min, self._stop_max)):
            reach = abs(vi) * horizon_s + ARMING_DISTANCE_RAD
            if qi > hi - reach or qi < lo + reach:
                armed.append(i)
        return armed

    def _add_stop_torque(self, joints: list[int], tau: np.ndarray) -> None:
        """tau += the unilateral spring-damper torque of the end stops of `joints` (pushes out, never pulls)."""
        q, dq = self._q, self._dq
        for i in joints:
            qi = float(q[i])
            if qi > self.stop_max_rad[i]:
                tau[i] += min(0.0, -self._stop_k[i] * (qi - self.stop_max_rad[i]) - self._stop_d[i] * float(dq[i]))
            elif qi < self.stop_min_rad[i]:
                tau[i] += max(0.0, -self._stop_k[i] * (qi - self.stop_min_rad[i]) - self._stop_d[i] * float(dq[i]))
