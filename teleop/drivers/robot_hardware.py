"""One side's robot hardware over any Transport: joint angles, velocities and the wrench in; joint torques out.

The same class runs the ViSHaRD10 (10 joints + JR3) and the slave arm (7 joints + JR3), over CAN or the I/O
board, as hardware.transport says. Lifecycle as ros2_control defines it, physically:

    UNCONFIGURED  no communication                      configure()  -> INACTIVE
    INACTIVE      communication up, states readable     activate()   -> ACTIVE
    ACTIVE        power requested, torques accepted     deactivate() -> INACTIVE
    ERROR         a device fault: power removed, states still readable; reset() -> INACTIVE
    FINALIZED     everything released                   shutdown() from any state

Hot path (real-time safe: no allocation beyond small arrays, no blocking, never raises on bad wire data):
- read(t_ns, period_ns) -> HardwareReading: encoders unwrapped (encoder_codec) with offset and direction,
  steps larger than the joint can move in the time between the two samples (JUMP_FACTOR x its velocity limit,
  over that time + JUMP_SLACK_S) refused as an encoder fault; velocity from the difference over the time since the joint's last fresh reading, low-passed
  (velocity_cutoff_hz), held while no reading comes; the JR3 counts through the full scales read from the
  device, the 6x6 calibration matrix and the tool's gravity removed (with a model: the sensor's orientation
  from the measured joints); the amplifiers' status.
- write(t_ns, period_ns, tau_nm): joint torques [N m] -> motor currents i = tau / (N eta kt), clipped to each
  joint's current limit; accepted only when ACTIVE (otherwise the amplifiers are commanded off, which keeps
  the devices' watchdogs fed).
A device fault (the transport's DeviceFault, an amplifier's fault, over-current or watchdog bit, an encoder
jump, the JR3's saturation bits, a joint without a new position for hardware.position_timeout_ms, the JR3 without
a new sample for hardware.jr3_timeout_ms) moves the hardware to ERROR in the read that
sees it; `error` names the device and the reason. What power does then is hardware.fault_reaction:
- "power_off": that cycle's write already commands every amplifier off (joints with brakes, or a test rig).
- "hold": the healthy joints stay powered and write() keeps taking torques (`holding`), so the node's safe state
  holds the arm with gravity compensation instead of dropping it (DESIGN.md section 8); the joints of each faulted
  device get no current. A non-finite torque still removes all power; deactivate() or reset() end the hold.
"""

from __future__ import annotations

import enum
import math
from collections import ChainMap
from dataclasses import dataclass, field

import numpy as np

from teleop.drivers import jr3_codec
from teleop.drivers.encoder_codec import EncoderCodec
from teleop.drivers.hardware_config import HardwareConfig
from teleop.drivers.tool_gravity import ToolWeight
from teleop.drivers.transport import AMP_ENABLED, AMP_FAULT, AMP_OVER_CURRENT, AMP_WATCHDOG, DeviceFault, Transport
from teleop.errors import HardwareError

JUMP_FACTOR = 4.0
"""An encoder step beyond this many times the joint's velocity limit over the elapsed time is not motion."""
JUMP_MIN_COUNTS = 64
"""Steps up to this many counts are never called a jump (quantisation, a count of noise)."""
JUMP_SLACK_S = 0.010
"""Added to the time between two samples: the devices' own timing jitter (a simulator catching up, a drive
sampling late) must not read as a jump; a real glitch (a bit error, a lost counter) is far larger."""

_AMP_FAULT_BITS = ((AMP_FAULT, "amplifier fault"), (AMP_OVER_CURRENT, "over-current"),
                   (AMP_WATCHDOG, "watchdog disabled the amplifier (no valid command in time)"))
_AMP_FAULT_MASK = AMP_FAULT | AMP_OVER_CURRENT | AMP_WATCHDOG
_count = np.count_nonzero
_AXES = ("fx", "fy", "fz", "mx", "my", "mz")


class HardwareState(enum.Enum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    ERROR = "error"
    FINALIZED = "finalized"


@dataclass(slots=True)
class HardwareReading:
    """One read(): the joints and the wrench as the laws use them, and what the devices said."""

    t_ns: int
    q_rad: np.ndarray  # (n,) joint angles
    dq_rad_s: np.ndarray  # (n,) filtered velocity
    wrench_sensor: np.ndarray  # (6,) [N, N m] calibrated, tool gravity removed, sensor frame, about its origin
    wrench_raw_sensor: np.ndarray  # (6,) [N, N m] calibrated, tool gravity not removed
    amp_status: np.ndarray  # (n,) uint8 AMP_* bits
    joints_fresh: np.ndarray  # (n,) bool
    jr3_fresh: bool
    powered: bool  # every amplifier reports AMP_ENABLED
    state: HardwareState
    faults: list[DeviceFault] = field(default_factory=list)  # first seen in this read
    counters: ChainMap = field(default_factory=ChainMap)  # live view: the hardware's and the transport's
    sample_t_ns: int = 0  # when the devices sampled the newest of q_rad (host clock) [ns]; 0: no angles yet


class RobotHardware:
    """A side's joints and JR3 over `transport`. model: the side's RobotModel (frame role "sensor") for tool
    gravity compensation; without it the tool's weight is not removed (wrench_sensor == wrench_raw_sensor).
    jump_slack_s: the devices' timing jitter allowed for in the encoder jump check (JUMP_SLACK_S; simulators in
    other processes on a loaded machine need more)."""

    def __init__(self, cfg: HardwareConfig, transport: Transport, model=None, velocity_cutoff_hz: float = 200.0,
                 jump_slack_s: float = JUMP_SLACK_S):
        if transport.n_joints != cfg.n_joints:
            raise HardwareError(f"transport serves {transport.n_joints} joints, the hardware config has {cfg.n_joints}")
        self.cfg = cfg
        self.transport = transport
        self.n = n = cfg.n_joints
        self.names = tuple(j.name for j in cfg.joints)
        self.state = HardwareState.UNCONFIGURED
        self.error: DeviceFault | None = None
        self.period_s = cfg.period_ns * 1e-9
        offsets = cfg.calibration.encoder_offset_counts or (0,) * n
        self.encoder = EncoderCodec.from_joints(cfg.joints, offsets)
        self._direction = np.array(cfg.calibration.encoder_direction or (1,) * n, dtype=float)
        self._counts_per_rad = self.encoder.counts_per_rev / (2 * np.pi)
        self._velocity_limit = np.array([j.velocity_limit_rad_s for j in cfg.joints])
        self._amps_per_nm = np.array([1.0 / j.torque_per_amp_nm for j in cfg.joints])
        self._current_limit = np.array([j.current_limit_a for j in cfg.joints])
        self._calibration = np.array(cfg.jr3.calibration_matrix, dtype=float)
        self._tool_mass = cfg.jr3.tool_mass_kg
        self._tool_weight = ToolWeight(self._tool_mass, cfg.jr3.tool_com_m)
        self._model = model
        if model is not None:
            import pinocchio as pin  # only with a model: the hardware runs without Pinocchio otherwise

            self._pin = pin
            self._data = model.model.createData()
            self._sensor_frame = model.frame_id("sensor")
            self._R_world_sensor = self._data.oMf[self._sensor_frame].rotation  # follows every FK on _data
        self._gravity_at_zero = np.zeros(6)
        self._lsb = None
        self.jr3_frame_counter = 0  # the JR3's frame counter of the newest read (u16), for telemetry
        # unwrapped counts less the offsets, held in float64 (exact below 2^53 counts): the angles' product and
        # the step's sum without an int64 -> float64 cast each cycle
        self._unwrapped_rel: np.ndarray | None = None
        self._last_raw = np.zeros(n, dtype=np.int32)  # int32: a difference wraps mod 2^32 as the counters do
        self._last_fresh_ns = np.zeros(n, dtype=np.int64)  # host time of each joint's last new position
        self._last_sample_ns = np.zeros(n, dtype=np.int64)  # when the devices sampled it (RawSample.sample_t_ns)
        # while every joint's last position came in the same read (the common case), these two times stand for
        # the two arrays above, which are then filled only when a read leaves that case (_spread_times)
        self._uniform_sample_ns: int | None = None
        self._uniform_fresh_ns = 0
        self._newest_sample_ns = 0  # the latest of them, as an int (HardwareReading.sample_t_ns)
        self._last_jr3_ns: int | None = None
        self._dq = np.zeros(n)
        self._velocity_cutoff_hz = float(velocity_cutoff_hz)
        self._jump_slack_s = float(jump_slack_s)
        # the common cycle's constants: one period since every joint's last reading
        self._rad_per_count = self._direction * self.encoder.resolution_rad
        self._jump_rate_counts_per_s = JUMP_FACTOR * self._velocity_limit * self._counts_per_rad
        self._allowed_one_period = np.maximum(self._jump_rate_counts_per_s * (self.period_s + jump_slack_s),
                                              JUMP_MIN_COUNTS)
        a = float(np.exp(-2.0 * np.pi * self._velocity_cutoff_hz * self.period_s))
        self._alpha_one_period = a
        self._velocity_gain_one_period = (1.0 - a) / self.period_s
        self._q = np.zeros(n)
        self._wrench_raw = np.zeros(6)
        self._wrench = np.zeros(6)
        self._current = np.zeros(n)
        self._zeros = np.zeros(n)
        # the common status, every amplifier enabled and no other bit, compared as bytes (one call instead of
        # two masks and counts)
        self._status_all_enabled = bytes([AMP_ENABLED]) * n
        self._all_true, self._none_true = np.ones(n, dtype=bool).tobytes(), np.zeros(n, dtype=bool).tobytes()
        self._counters_view: ChainMap | None = None  # built once per transport counters dict (a live view)
        self._counters_of: dict | None = None
        self._reported: set[tuple[str, str]] = set()
        self.counters: dict[str, int] = {"encoder_jumps": 0, "writes_refused": 0, "current_clipped": 0,
                                         "non_finite_torque": 0}
        self._joint_device = self._joint_devices()
        self._jr3_device = cfg.jr3_device().name if cfg.transport == "can" else "jr3"
        self._jr3_timeout_ns = cfg.jr3_timeout_ms * 1_000_000
        self._hold_on_fault = cfg.fault_reaction == "hold"
        self.holding = False  # ERROR with the healthy joints still powered (fault_reaction "hold")
        self._unpowered = np.zeros(n, dtype=bool)  # the joints of the faulted devices while holding
        self._position_timeout_ns = cfg.position_timeout_ms * 1_000_000

    @classmethod
    def from_config(cls, cfg: HardwareConfig, model=None, **options) -> RobotHardware:
        """The robot hardware over the transport cfg.transport names (CanTransport or IoBoardTransport)."""
        if cfg.transport == "can":
            from teleop.drivers.can_transport import CanTransport

            transport = CanTransport(cfg)
        else:
            from teleop.drivers.io_board_transport import IoBoardTransport

            transport = IoBoardTransport(cfg)
        return cls(cfg, transport, model, **options)

    def _joint_devices(self) -> tuple[str, ...]:
        if self.cfg.transport == "can":
            by_joint = {d.joint: d.name for d in self.cfg.drives()}
            return tuple(by_joint[name] for name in self.names)
        return tuple(f"io_board amplifier {ch} ({name})" for ch, name in zip(self.cfg.io_board.amplifier_channel,
                                                                             self.names))

    # --- lifecycle (not real-time) -----------------------------------------------------------------------
    def configure(self) -> None:
        """UNCONFIGURED -> INACTIVE: bring the transport up, read the JR3's full scales."""
        self._expect("configure", HardwareState.UNCONFIGURED)
        self.transport.configure()
        fs = np.asarray(self.transport.jr3_full_scales)
        self._lsb = jr3_codec.lsb_per_count(fs[:3], fs[3:])
        self._counts_to_wrench = self._calibration * self._lsb  # C diag(lsb): column j scaled by axis j's lsb
        self.state = HardwareState.INACTIVE

    def activate(self) -> None:
        """INACTIVE -> ACTIVE: request power (the amplifiers report AMP_ENABLED a few cycles later: `powered`)."""
        self._expect("activate", HardwareState.INACTIVE)
        if self._unwrapped_rel is None:
            raise HardwareError("activate: no encoder reading yet; read() until the joints are fresh")
        self.transport.activate()
        self.state = HardwareState.ACTIVE

    def deactivate(self) -> None:
        """ACTIVE -> INACTIVE: remove power. In ERROR while holding: remove power and stay in ERROR."""
        self._expect("deactivate", HardwareState.ACTIVE, HardwareState.ERROR)
        self.transport.deactivate()
        if self.state == HardwareState.ERROR:
            self._end_hold()
            return
        self.state = HardwareState.INACTIVE

    def reset(self) -> None:
        """ERROR -> INACTIVE: power off (a hold ends), forget the faults (the devices' own reset happens on the
        next activation)."""
        self._expect("reset", HardwareState.ERROR)
        if self.holding:
            self.transport.deactivate()
            self._end_hold()
        self.error = None
        self._reported.clear()
        self.state = HardwareState.INACTIVE

    def zero_jr3(self) -> None:
        """The JR3's current load becomes its zero; the tool's weight at this pose is remembered so that gravity
        compensation keeps removing only the change of the tool's weight (not real-time)."""
        self.transport.zero_jr3()
        self._gravity_at_zero = self._tool_gravity()

    def shutdown(self) -> None:
        """Any state -> FINALIZED: power off, release the transport; idempotent."""
        if self.state == HardwareState.FINALIZED:
            return
        try:
            if self.state in (HardwareState.ACTIVE, HardwareState.ERROR):
                self.transport.deactivate()
        finally:
            self.transport.close()
            self.state = HardwareState.FINALIZED

    def _expect(self, what: str, *states: HardwareState) -> None:
        if self.state not in states:
            raise HardwareError(f"{what}: the hardware is {self.state.value}, allowed only when "
                                f"{' or '.join(s.value for s in states)}")

    # --- hot path ----------------------------------------------------------------------------------------
    def read(self, t_ns: int, period_ns: int) -> HardwareReading:
        """The newest joint state and wrench; faults seen now move the hardware to ERROR at once.

        The arrays of the reading are the hardware's newest values, never written into afterwards (each read
        makes new ones); `counters` is a live view of the transport's and the hardware's counters."""
        raw = self.transport.read(t_ns, period_ns)
        self.jr3_frame_counter = raw.jr3_frame_counter
        faults = [f for f in raw.faults if self._first(f)] if raw.faults else []
        fresh = raw.joints_fresh
        # which joints are fresh by one bytes compare (np.count_nonzero costs a Python-level wrapper)
        flags = fresh.tobytes()
        all_fresh = flags == self._all_true
        if flags != self._none_true:  # some joint fresh
            jumps = self._update_joints(t_ns, raw.sample_t_ns or t_ns, raw.counts, fresh, all_fresh)
            if jumps:
                faults.extend(jumps)
        if self._unwrapped_rel is not None and not all_fresh:
            faults.extend(self._silent_joints(t_ns))
        status = raw.amp_status
        powered = status.tobytes() == self._status_all_enabled
        if not powered:
            if _count(status & _AMP_FAULT_MASK):
                faults.extend(self._amplifier_faults(status))
            powered = _count(status & AMP_ENABLED) == self.n
        if raw.jr3_fresh or self._last_jr3_ns is not None:
            wrench_faults = self._update_wrench(t_ns, raw)
            if wrench_faults:
                faults.extend(wrench_faults)
        if faults and self.state != HardwareState.FINALIZED:
            for f in faults:  # the first sets the error; while holding, each one's joints lose their current
                self._fail(f)
        # the transport's arrays may be its own buffers, updated in place next read: the reading keeps copies
        if raw.counters is not self._counters_of:
            self._counters_of = raw.counters
            self._counters_view = ChainMap(self.counters, raw.counters)
        return HardwareReading(t_ns, self._q, self._dq, self._wrench, self._wrench_raw, status.copy(), fresh.copy(),
                               raw.jr3_fresh, powered, self.state, faults, self._counters_view,
                               self._newest_sample_ns)

    def _silent_joints(self, t_ns: int) -> list[DeviceFault]:
        if self._uniform_sample_ns is not None:  # every joint's last position came at one time: one comparison
            if t_ns - self._uniform_fresh_ns <= self._position_timeout_ns:
                return []  # a read without new positions within the timeout (a late answer): nothing to spread
            self._spread_times()
        faults = []
        for i in np.flatnonzero(t_ns - self._last_fresh_ns > self._position_timeout_ns):
            f = DeviceFault(self._joint_device[i], f"no position of joint {self.names[i]} for more than "
                                                   f"{self.cfg.position_timeout_ms} ms")
            if self._first(f):
                faults.append(f)
        return faults

    def _amplifier_faults(self, status: np.ndarray) -> list[DeviceFault]:
        faults = []
        for bit, why in _AMP_FAULT_BITS:
            for i in np.flatnonzero(status & bit):
                f = DeviceFault(self._joint_device[i], why)
                if self._first(f):
                    faults.append(f)
        return faults

    def write(self, t_ns: int, period_ns: int, tau_nm: np.ndarray) -> bool:
        """Joint torques [N m] (n,) to the amplifiers when ACTIVE (True); otherwise they are commanded off
        (False). A non-finite torque is a fault: nothing of it reaches a device."""
        if self.state == HardwareState.UNCONFIGURED or self.state == HardwareState.FINALIZED:
            return False
        if self.state != HardwareState.ACTIVE and not self.holding:
            self.counters["writes_refused"] += 1
            self.transport.write(t_ns, period_ns, False, self._zeros)
            return False
        tau = np.asarray(tau_nm, dtype=float)
        if tau.shape != (self.n,) or not math.isfinite(tau.dot(tau)):  # one NaN or inf makes the sum non-finite
            self.counters["non_finite_torque"] += 1
            self._fail(DeviceFault("robot_hardware", f"torque command {tau.tolist()} is not {self.n} finite values"),
                       power_off=True)
            self.transport.write(t_ns, period_ns, False, self._zeros)
            return False
        i = np.multiply(tau, self._amps_per_nm, out=self._current)
        if (np.abs(i) > self._current_limit).tobytes() != self._none_true:
            self.counters["current_clipped"] += 1
            np.clip(i, -self._current_limit, self._current_limit, out=i)
        if self.holding:
            i[self._unpowered] = 0.0
        self.transport.write(t_ns, period_ns, True, i)
        return True

    @property
    def has_positions(self) -> bool:
        """The joint angles are known: a read has had every joint fresh at once (the first angles need all of
        them, so a joint fresh in one read and another in the next are not enough), and activate() may run."""
        return self._unwrapped_rel is not None

    @property
    def current_command_a(self) -> np.ndarray:
        """The motor currents [A] (n,) of the last accepted write (a copy)."""
        return self._current.copy()

    # --- pieces of read ----------------------------------------------------------------------------------
    def _first(self, f: DeviceFault) -> bool:
        """True the first time a (device, reason) is seen since the last reset: a fault is reported once."""
        key = (f.device, f.reason)
        if key in self._reported:
            return False
        self._reported.add(key)
        return True

    def _fail(self, fault: DeviceFault, power_off: bool = False) -> None:
        """The hardware's reaction to a device fault (hardware.fault_reaction); power_off: remove all power
        whatever the reaction (a torque command that cannot be trusted)."""
        if self.holding:  # a further fault while holding: its joints lose current too, or all power goes
            if power_off:
                self.transport.deactivate()
                self._end_hold()
            else:
                self._unpowered |= self._joints_of(fault.device)
                if self._unpowered.all():  # no healthy joint left to hold with
                    self.transport.deactivate()
                    self._end_hold()
            return
        if self.state == HardwareState.ERROR:
            return
        if self.state == HardwareState.ACTIVE:
            joints = self._joints_of(fault.device)
            if self._hold_on_fault and not power_off and not joints.all():
                self.holding = True
                self._unpowered[:] = joints
            else:
                self.transport.deactivate()
        if self.state in (HardwareState.ACTIVE, HardwareState.INACTIVE):
            self.error = fault
            self.state = HardwareState.ERROR

    def _joints_of(self, device: str) -> np.ndarray:
        """(n,) bool: the joints the device drives or reads (none for the JR3 or the host's own checks)."""
        return np.array([d == device or device == f"encoder {name}" for d, name in zip(self._joint_device, self.names)],
                        dtype=bool)

    def _end_hold(self) -> None:
        self.holding = False
        self._unpowered[:] = False

    def _update_joints(self, t_ns: int, sample_t_ns: int, counts: np.ndarray, fresh: np.ndarray,
                       all_fresh: bool) -> list[DeviceFault]:
        """t_ns: this read; sample_t_ns: when the devices sampled the positions (host clock), for the elapsed
        time of the jump check and the velocity; the position timeout runs on t_ns."""
        raw = counts.astype(np.int32)  # a copy (a transport may update its sample in place); 32-bit counters
        if self._unwrapped_rel is None:
            if not all_fresh:
                return []  # the first angles need every joint's reading
            self._unwrapped_rel = (self.encoder.first_unwrapped(raw) - self.encoder.offset_counts).astype(np.float64)
            self._last_raw = raw
            self._uniform_sample_ns = self._newest_sample_ns = sample_t_ns
            self._uniform_fresh_ns = t_ns
            self._q = self._angles()
            return []
        step = raw - self._last_raw  # int32 arithmetic wraps mod 2^32: the shortest step, as the counters wrap
        last_ns = self._uniform_sample_ns
        if all_fresh and last_ns is not None:
            # the common cycle: every joint fresh, all sampled at one time. One period after the last the
            # constants are precomputed; after any other interval (a node passes its wake-up time, a period
            # plus its lateness) the same update with scalars for that interval, as exact as the general one
            elapsed_ns = sample_t_ns - last_ns
            big = np.abs(step, dtype=np.float64)  # in float: |-2^31| does not overflow
            jumped = (big > self._allowed_one_period).tobytes() != self._none_true
            if elapsed_ns == self.cfg.period_ns:
                alpha, gain = self._alpha_one_period, self._velocity_gain_one_period
            else:
                elapsed_s = max(elapsed_ns, self.cfg.period_ns) * 1e-9
                alpha = math.exp(-2.0 * math.pi * self._velocity_cutoff_hz * elapsed_s)
                gain = (1.0 - alpha) / elapsed_s
                if jumped:  # beyond one period's bound: judged by this (longer) interval's
                    jumped = _count(big > np.maximum(self._jump_rate_counts_per_s * (elapsed_s + self._jump_slack_s),
                                                     JUMP_MIN_COUNTS))
            if not jumped:
                self._unwrapped_rel += step
                self._last_raw = raw
                self._uniform_sample_ns = self._newest_sample_ns = sample_t_ns
                self._uniform_fresh_ns = t_ns
                q_prev = self._q
                self._q = q = self._unwrapped_rel * self._rad_per_count
                dq = q - q_prev
                dq *= gain
                dq += alpha * self._dq
                self._dq = dq
                return []
        self._spread_times()
        last = self._last_sample_ns
        elapsed_s = np.maximum(sample_t_ns - last, self.cfg.period_ns) * 1e-9
        allowed = np.maximum(self._jump_rate_counts_per_s * (elapsed_s + self._jump_slack_s), JUMP_MIN_COUNTS)
        jump = fresh & (np.abs(step, dtype=np.float64) > allowed)
        ok = fresh & ~jump
        self._unwrapped_rel = self._unwrapped_rel + np.where(ok, step, 0)
        self._last_raw = np.where(ok, raw, self._last_raw)
        self._last_sample_ns = np.where(ok, sample_t_ns, last)
        self._newest_sample_ns = int(self._last_sample_ns.max())
        self._last_fresh_ns = np.where(ok, t_ns, self._last_fresh_ns)
        if _count(ok) == self.n:  # every joint took this sample: the common case again from the next read
            self._uniform_sample_ns, self._uniform_fresh_ns = sample_t_ns, t_ns
        q_prev = self._q
        self._q = self._angles()
        # velocity: the difference over the time since each joint's last reading through a first-order low-pass
        # (exact for that interval), so a late or lost sample neither zeroes it nor spikes it
        alpha = np.exp(-2.0 * np.pi * self._velocity_cutoff_hz * elapsed_s)
        self._dq = np.where(ok, alpha * self._dq + (1.0 - alpha) * (self._q - q_prev) / elapsed_s, self._dq)
        faults = []
        if _count(jump):
            self.counters["encoder_jumps"] += int(jump.sum())
            for i in np.flatnonzero(jump):
                f = DeviceFault(f"encoder {self.names[i]}",
                                f"reading jumped {int(step[i])} counts, at most {int(allowed[i])} possible")
                if self._first(DeviceFault(f.device, "jump")):
                    faults.append(f)
        return faults

    def _spread_times(self) -> None:
        """The per-joint time arrays from the common case's two times, before a read that treats joints apart."""
        if self._uniform_sample_ns is not None:
            self._last_sample_ns[:] = self._uniform_sample_ns
            self._last_fresh_ns[:] = self._uniform_fresh_ns
            self._uniform_sample_ns = None

    def _angles(self) -> np.ndarray:
        return self._unwrapped_rel * self._rad_per_count

    def _tool_gravity(self) -> np.ndarray:
        if self._model is None or self._tool_mass == 0.0:
            return np.zeros(6)
        # the joints' placements and the sensor frame's alone (framesForwardKinematics places every frame)
        self._pin.forwardKinematics(self._model.model, self._data, self._q)
        self._pin.updateFramePlacement(self._model.model, self._data, self._sensor_frame)
        return self._tool_weight.wrench_sensor(self._R_world_sensor)

    def _update_wrench(self, t_ns: int, raw) -> list[DeviceFault]:
        faults = []
        device = self._jr3_device
        if raw.jr3_fresh:
            self._last_jr3_ns = t_ns
            error = raw.jr3_error_word
            if error & jr3_codec.ERROR_SATURATED_ANY:
                axes = [a for a, bit in zip(_AXES, jr3_codec.ERROR_SATURATED_AXIS) if error & bit]
                f = DeviceFault(device, f"saturated ({', '.join(axes)} beyond full scale)")
                if self._first(DeviceFault(device, "saturated")):
                    faults.append(f)
            if not error & jr3_codec.ERROR_SYSTEM_BUSY and self._lsb is not None:
                self._wrench_raw = w = self._counts_to_wrench.dot(raw.jr3_counts)  # C diag(lsb) counts
                if self._model is not None and self._tool_mass != 0.0:
                    w = w - self._tool_gravity()
                    w += self._gravity_at_zero
                self._wrench = w
        elif self._last_jr3_ns is not None and t_ns - self._last_jr3_ns > self._jr3_timeout_ns:
            f = DeviceFault(device, f"no sample for more than {self.cfg.jr3_timeout_ms} ms")
            if self._first(f):
                faults.append(f)
        return faults
