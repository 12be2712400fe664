"""What both sides' cores share: the node state machine of DESIGN.md section 8 around a side's pipeline, the link's
loss policy, the velocity estimate, the last valid peer message, the safe state and the telemetry record.

A side (master_core.py, slave_core.py) supplies its pipeline step (`_run`), its safe-state message
(`_safe_message`), the re-anchoring at the measured pose (`_anchor`) and its telemetry channels. Each cycle, in
this order:
  1. the velocity estimate from q and the time it was sampled (sample_t_ns, else t_ns; kept, not updated, when
     q is not finite or no newer than the last);
  2. the loss policy advances by whether a valid peer message came, which becomes the last valid one;
  3. the state machine: stop -> STOPPING; a fault (the hardware's, the wrapper's, non-finite q, amplifiers that
     went off while running) -> FAULT; reset in FAULT -> READY re-anchored (refused while the cause persists);
     CONFIGURED -> READY once powered, re-anchored;
  4. READY/ENGAGED: the pipeline; an UnsafeCommand from it (non-finite input, measured q outside its limits, at
     the slave a joint beyond its following-error window) is a fault of this same cycle, never an exception out
     of step();
  5. every other state: the safe state (safe_state.py), holding the pose measured when it began.
Pure: no clock, no I/O, no logging; `event` is the one log line a wrapper prints.
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers.link_loss import STATE_CODES, LossPolicy
from teleop.controllers.node_state import RUNNING, TRANSITIONS, NodeState
from teleop.controllers.node_telemetry import node_channels
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.safe_state import hold_damping, hold_torque
from teleop.controllers.safety import shape_torque
from teleop.controllers.side_io import CoreOutput, CoreRequests, SideSensing
from teleop.controllers.telemetry_schema import HEADER_FIELDS, TelemetryChannel, TelemetrySchema, key, record_packer
from teleop.controllers.velocity_estimate import VelocityEstimator
from teleop.errors import TeleopError, UnsafeCommand

# the states as module constants: an enum member's attribute lookup on its class costs a descriptor call
_INIT, _CONFIGURED, _READY, _ENGAGED, _FAULT, _STOPPING = (NodeState.INIT, NodeState.CONFIGURED, NodeState.READY,
                                                           NodeState.ENGAGED, NodeState.FAULT, NodeState.STOPPING)
ZERO6 = np.zeros(6)
ZERO6.setflags(write=False)
ZERO6_FLOATS = (0.0,) * 6  # ZERO6's values, for a packer
REDAMP_RAD = 0.1  # a safe state's damping is set again once a joint has moved this far from where it was set
NODE_FLOAT_TOPICS = ("joint_state", "wrench")  # the node channels the core fills (all float64)


class CoreOrderError(TeleopError):
    """A wrapper called the core out of order (step before configure, configure twice)."""


class SideCore:
    """The shared part of MasterCore and SlaveCore. Not thread-safe; step() is real-time safe."""

    side = ""

    def __init__(self, model: RobotModel, period_ns: int, loss: LossPolicy, velocity_cutoff_hz: float,
                 float_channels: tuple[TelemetryChannel, ...], other_channels: tuple[TelemetryChannel, ...],
                 hold_stiffness: float, hold_damping_floor: float, hold_damping_ratio: float = 0.0,
                 hold_time_constant_s: float = 0.0):
        self.model = model
        self.n = model.n
        self.period_ns = int(period_ns)
        self.dt = self.period_ns * 1e-9
        self.loss = loss
        self.freshness = loss.freshness(self.period_ns)
        self.velocity = VelocityEstimator(np.zeros(self.n), self.dt, velocity_cutoff_hz)
        self.state = NodeState.INIT
        self.peer = None  # the last valid message of the peer
        self._link, self._link_code = self.freshness.state, self.freshness.code  # this cycle's, set by step()
        self._sensing: SideSensing | None = None  # this cycle's, set by step()
        self.cycle = 0
        self._limits = model.limits
        self._hold_stiffness = float(hold_stiffness)
        self._hold_gains = (float(hold_damping_floor), float(hold_damping_ratio), float(hold_time_constant_s))
        self._hold_damping = np.full(self.n, float(hold_damping_floor))  # per joint, set with q_hold (_hold_at)
        self._damped_at = np.zeros(self.n)  # the pose the damping was set for
        # amplifiers off in the safe state only when every joint has a brake: the HAL switches them together
        self._braked = all(j.has_brake for j in model.joints)
        self._tau = np.zeros(self.n)  # the last torque commanded (the safe state slews from it)
        self.q_hold = np.zeros(self.n)

        node = {c.topic.rsplit("/", 1)[-1]: c for c in node_channels(self.side, self.n)}
        first = tuple(node[name] for name in NODE_FLOAT_TOPICS)
        rest = tuple(c for name, c in node.items() if name not in NODE_FLOAT_TOPICS)
        # the side's float channels and the node's joint state and wrench lead the record: one contiguous float64
        # block after the header, followed by the side's other channels
        self.schema = TelemetrySchema(self.side, float_channels + first + other_channels + rest)
        self.record = self.schema.new_record()
        floats = [(c, f) for c in float_channels + first for f in c.fields]
        if any(f.dtype != "float64" for _, f in floats):
            raise ValueError(f"{self.side} core: the leading telemetry channels must be float64")
        width = sum(int(np.prod(f.shape, dtype=int)) for _, f in floats)
        offset = sum(np.dtype(t).itemsize for _, t in HEADER_FIELDS)
        raw = self.record.reshape(1).view(np.uint8)
        self._floats = raw[offset:offset + 8 * width].view(np.float64)  # the block, a view of the record
        # the core writes its fields of the record by struct packers on its bytes (record_packer): the header, the
        # float block and the side's other channels that follow it with one pack_into per cycle (a side's
        # _record_packer), the node state with another. Why: one pack_into of the values as Python floats and
        # ints costs less than np.concatenate of the same pieces (which converts each piece that is not an array,
        # a float or a list, to one first) and far less than assigning each 0-d field
        self._bytes = memoryview(raw)
        self._node_state = record_packer(self.record.dtype, (f"/{self.side}/state:state",
                                                             f"/{self.side}/state:engaged"))
        self._float_slices = {}
        i = 0
        for c, f in floats:
            w = int(np.prod(f.shape, dtype=int))
            self._float_slices[key(c, f)] = slice(i, i + w)
            i += w

    def _record_packer(self, *fields: str):
        """record_packer of the header, the float block and `fields` (those the side fills of the channels that
        follow the block, in record order): (packer, offset) for `pack_into(self._bytes, offset, cycle, t_ns,
        *block values, *field values)`."""
        return record_packer(self.record.dtype, ("cycle", "t_ns", *self._float_slices, *fields))

    # --- what a side supplies -----------------------------------------------------------------------------
    def _anchor(self, q: np.ndarray) -> None:
        raise NotImplementedError

    def _run(self, sensing: SideSensing, q: np.ndarray, dq: np.ndarray, requests: CoreRequests):
        """The pipeline's cycle: (tau, message, status, engaged, cause of an engagement change); fills the record's
        header, float block and the side's other channels. May raise UnsafeCommand."""
        raise NotImplementedError

    def _safe_message(self, q: np.ndarray, tau: np.ndarray, dq: np.ndarray):
        """The message to the peer in a safe state, and its status; fills the record as _run does."""
        raise NotImplementedError

    def passivity_energies(self):
        """The passivity layer's energies after the last step (PortEnergies, copies): the wrapper puts them in the
        link statistics. Real-time safe."""
        layer = self.pipeline.passivity
        return layer.observer.snapshot(layer.dissipated_power_w)

    # --- the state machine --------------------------------------------------------------------------------
    def configure(self, sensing: SideSensing) -> None:
        """INIT -> CONFIGURED: the hardware is readable; the pipeline and the velocity estimate start at rest at the
        measured pose, which the safe state holds until power comes."""
        if self.state != NodeState.INIT:
            raise CoreOrderError(f"{self.side} core: configure in {self.state.name}; allowed only in INIT")
        q = np.asarray(sensing.q_rad, dtype=float)
        if q.shape != (self.n,) or not np.isfinite(q).all():
            raise CoreOrderError(f"{self.side} core: configure needs {self.n} finite joint positions, got {q.tolist()}")
        self.velocity.reset(q, _sampled_at(sensing))
        self._anchor(q)
        self._hold_at(q)
        self._tau = self.model.gravity_torque(q)
        self.state = NodeState.CONFIGURED

    def step(self, sensing: SideSensing, peer, requests: CoreRequests) -> CoreOutput:
        """One cycle. peer: the newest valid message decoded this cycle, or None. Never raises on bad data: it
        becomes a fault of this cycle (CoreOrderError only for a step before configure)."""
        self._sensing = sensing  # for a safe state's message (_sensor_wrench)
        if peer is not None:  # the peer's input energy, for the observer of the channel it feeds, in any state
            self.pipeline.passivity.observer.receive(peer.energy_in_j)  # the layer's receive(), without its call
        before = self.state
        if before == _INIT:
            raise CoreOrderError(f"{self.side} core: step before configure")
        q = sensing.q_rad
        finite = q.shape == (self.n,) and math.isfinite(q.dot(q))  # a nan or inf anywhere makes the sum not finite
        if finite:  # the velocity at the angles' sample time (_sampled_at, inlined)
            dq = self.velocity.update_at(q, sensing.t_ns if sensing.sample_t_ns is None else sensing.sample_t_ns)
        else:
            dq = self.velocity.v
        received = peer is not None
        # the link's state and code of this cycle, read once (LinkFreshness derives them per access)
        self._link = link = self.freshness.update(received)
        self._link_code = STATE_CODES[link]
        if received:
            self.peer = peer
        state, cause, event = before, "", ""
        if before != _STOPPING:
            if requests.stop:
                state, cause = _STOPPING, "stop requested"
            else:
                fault = sensing.fault or requests.fault
                if not fault and not finite:
                    fault = f"joint positions not {self.n} finite values: {np.asarray(q).tolist()}"
                if not fault and not sensing.powered and before in RUNNING:
                    fault = "amplifiers off while running"
                if fault and before != _FAULT:
                    state, cause = _FAULT, fault
                elif requests.reset:
                    if before != _FAULT:
                        event = f"{self.side}: reset refused in {before.name} (only FAULT resets)"
                    elif fault:
                        event = f"{self.side}: reset refused, the fault persists: {fault}"
                    else:
                        self._anchor(q)
                        state = _READY if sensing.powered else _CONFIGURED
                        cause = "reset, re-anchored at the measured pose"
                if state == _CONFIGURED and sensing.powered and not fault:
                    if before == _CONFIGURED:
                        self._anchor(q)
                    state, cause = _READY, cause or "amplifiers on"
        out = None
        mid, second = state, ""  # the pipeline's engagement may take a second arrow in the same cycle
        if state in RUNNING:
            try:
                tau, message, status, engaged, why = self._run(sensing, q, dq, requests)
            except UnsafeCommand as exc:
                state, second = _FAULT, str(exc)
            else:
                state = _ENGAGED if engaged else _READY
                second = why
                self._tau = tau
                out = (tau, True, message, status)
        # a state changed this cycle, also where it came back (a reset from FAULT that faulted again at once)
        changed = state != before or mid != before
        if out is None:
            if changed:  # a safe state begins: it holds the pose of this moment
                self._hold_at(q if finite else self.velocity.q_prev)
            out = self._safe(q if finite else self.q_hold, dq)
        if changed:
            lines = []
            for a, b, why in ((before, mid, cause), (mid, state, second)):
                if a == b:
                    continue
                if (a, b) not in TRANSITIONS:  # a programming error of this class, never of the data
                    raise CoreOrderError(f"{self.side} core: {a.name} -> {b.name} is no transition")
                lines.append(f"{a.name} -> {b.name}: {why}")
            event = f"{self.side}: " + "; ".join(lines)
        self.state = state
        tau, power, message, status = out
        packer, at = self._node_state
        packer.pack_into(self._bytes, at, state, state == _ENGAGED)
        self.cycle += 1
        return CoreOutput(state, tau, power, message, self._link_code, status, self.record, event)

    def _hold_at(self, q: np.ndarray) -> None:
        """The safe state's pose q_hold, and its per-joint damping from the inertia there."""
        self.q_hold = np.array(q, dtype=float)
        self._damp_at(self.q_hold)

    def _damp_at(self, q: np.ndarray) -> None:
        """The safe state's per-joint damping from the inertia at q (safe_state.hold_damping): one mass matrix
        when a safe state begins, and again only once the arm has moved REDAMP_RAD from where it was last set
        (the master's handle, which the operator moves in the safe state), not per cycle."""
        floor, ratio, time_constant = self._hold_gains
        self._damped_at = np.array(q, dtype=float)
        if ratio > 0 or time_constant > 0:
            self._hold_damping = hold_damping(self.model.mass_matrix(q), self.dt, floor, self._hold_stiffness,
                                              ratio, time_constant)

    @property
    def hold_damping(self) -> np.ndarray:
        """The safe state's joint damping D [N m s/rad] (n,) at the pose it holds (a copy)."""
        return self._hold_damping.copy()

    def _safe(self, q: np.ndarray, dq: np.ndarray):
        """The safe state's torque (hold the pose q_hold, gravity compensated, damped), power and message."""
        if np.abs(q - self._damped_at).max() > REDAMP_RAD:
            self._damp_at(q)
        tau = hold_torque(self.model.gravity_torque(q), q, dq, self.q_hold, self._hold_stiffness, self._hold_damping)
        tau, _, _, _ = shape_torque(tau, self._tau, self.dt, self._limits)
        self._tau = tau
        message, status = self._safe_message(q, tau, dq)
        return tau, not self._braked, message, status

    def _sensor_wrench(self) -> np.ndarray | None:
        """This cycle's sensor wrench for a safe state's telemetry and message, None where it is not finite (the
        side takes it as zero; a running cycle's pipeline refuses it instead)."""
        w = self._sensing.wrench_sensor
        return w if math.isfinite(w.dot(w)) else None

    def floats(self, name: str) -> np.ndarray:
        """The record's float64 values of `name` ("topic:field", a leading channel) as a view of the block."""
        return self._floats[self._float_slices[name]]


def _sampled_at(sensing: SideSensing) -> int:
    """When the angles of `sensing` were sampled [ns]: the devices' time where the wrapper knows it, else t_ns."""
    return sensing.t_ns if sensing.sample_t_ns is None else sensing.sample_t_ns
