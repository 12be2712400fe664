"""The real-time node of one side: the side's core (teleop/controllers/master_core.py, slave_core.py) wrapped
with the HAL, the UDP link endpoint, the fixed-rate loop on CLOCK_MONOTONIC, the recorder process and systemd's
notify protocol (DESIGN.md sections 2, 3, 8, 10). Composition only: what the side does lives in its core.

Start-up: the core and its telemetry schema; the link's and the live view's addresses bound and released (one
the node cannot bind is a ConfigError naming its key, before anything runs); the recorder process (forked
before the link endpoint, so it inherits no socket or bus); the link endpoint; the real-time set-up (the gc
frozen with what start-up made; slow, so before the devices are reached); the hardware configured and read
until every joint has a position; then the core configured at the pose measured now, the hardware activated,
READY=1, and the loop's first cycle one period later: between the first reading and power only a few periods
pass, so an arm without brakes does not sag. One cycle, at each deadline:

    reading = hw.read(t, T); packet = endpoint.poll(t)
    slave: camera_head.step(t, packet's payload) (rt/node_camera_head.py, [hardware.camera_head]; its fault is a
           device fault of the node)
    master: trackers.step(t, T, requests) (psi and the head from [hardware.elbow_tracker] / [hardware.hmd])
    out = core.step(SideSensing(...), packet's payload or None, CoreRequests(engage, stop, fault))
    hw.write(t, T, out.tau_nm) (the amplifiers switched off when not out.power)
    the message to the peer encoded by the link session and sent
    out.record's loop/link/HAL fields filled; recorder.push(out.record)
    out.event logged (one line), STATUS= sent; at FAULT the recorder writes the black box with the reason

A device fault (from the HAL), an exception of the HAL, or a run of missed deadlines longer than
node.overrun_fault_cycles is handed to the core as a fault: it takes its safe state in that cycle; SIGUSR1 asks
for the reset (FAULT -> READY, the hardware's ERROR cleared; a fault that persists comes back). SIGTERM and
SIGINT (or the end of node.duration_s) ask the core to stop: it holds its safe state (STOPPING) for
node.stop_hold_ms, then the amplifiers are switched off, the hardware shut down and the recorder finished.
"""

from __future__ import annotations

import os
import signal
import sys
import time

import numpy as np

from teleop.drivers.robot_hardware import RobotHardware
from teleop.link.packets import TYPE_COMMAND, TYPE_FEEDBACK
from teleop.link.session import LinkSession
from teleop.rt.clocks import MonotonicClock
from teleop.rt.cycle_phases import CyclePhases
from teleop.rt.fixed_rate_loop import FixedRateLoop
from teleop.rt.node_config import NodeSetup
from teleop.rt.node_hardware import StartupStopped, apply_power, fault_text, power_down, wait_for_positions
from teleop.rt.node_report import NodeRun
from teleop.rt.sd_notify import Notifier

# the counters of the transports that are bus or datagram errors (the HAL channel's bus_errors)
_ERROR_COUNTERS = ("error_frames", "bus_error_passive", "bus_off", "rx_errors", "tx_errors", "bad_length",
                   "unknown_id", "recv_errors", "send_errors", "dropped_truncated", "dropped_oversized",
                   "dropped_bad_magic", "dropped_bad_version", "dropped_bad_type", "dropped_bad_crc")

# how long the recorder process may take to write what it has not yet written at the stop (it falls behind
# only on a machine too loaded for it; its ring holds node.recording.ring_cycles)
RECORDER_STOP_TIMEOUT_S = 120.0
_phase_ns = time.perf_counter_ns  # the phases' clock: CLOCK_MONOTONIC, whatever clock the loop runs on


def build_core(setup: NodeSetup):
    """The side's core and its model (Pinocchio), from the setup's side config (its [link_loss] included)."""
    from teleop.controllers.models import master_model, slave_model

    cfg = setup.side_config
    if setup.node.side == "master":
        from teleop.controllers.master_core import MasterCore

        model = master_model(cfg)
        return MasterCore(cfg, model), model
    from teleop.controllers.slave_core import SlaveCore

    model = slave_model(cfg)
    devices = ()
    if setup.hardware.camera_head is not None:  # its channel in the slave's record (rt/node_camera_head.py fills it)
        from teleop.controllers.camera_head_core import CAMERA_HEAD_CHANNEL

        devices = (CAMERA_HEAD_CHANNEL,)
    return SlaveCore(cfg, model, device_channels=devices), model


class _RecordFields:
    """Views into the core's record of the fields the wrapper owns (node_telemetry's loop, link and HAL
    channels), made once: assigning through a view costs a third of a lookup by name every cycle."""

    def __init__(self, record: np.ndarray, side: str):
        names = record.dtype.names
        view = lambda channel, name: record[f"/{side}/{channel}:{name}"]  # noqa: E731
        missing = [f"/{side}/{c}:{n}" for c, n in self.FIELDS if f"/{side}/{c}:{n}" not in names]
        if missing:
            raise RuntimeError(f"the {side} core's telemetry schema lacks the node fields {missing}")
        self.record = record
        (self.lateness, self.work, self.overruns, self.rtt, self.received, self.lost, self.rejected,
         self.drive_status, self.bus_errors, self.sensor_frame, self.current) = (view(c, n) for c, n in self.FIELDS)
        self.cycle, self.t_ns = record["cycle"], record["t_ns"]

    FIELDS = (("loop", "lateness_ns"), ("loop", "work_ns"), ("loop", "overruns"), ("link", "rtt_ns"),
              ("link", "received"), ("link", "lost"), ("link", "rejected"), ("hal", "drive_status"),
              ("hal", "bus_errors"), ("hal", "sensor_frame"), ("joint_state", "current_a"))


class Node:
    """One side's node, built from a loaded NodeSetup; `run()` until stopped, then the NodeRun report."""

    def __init__(self, setup: NodeSetup, *, clock=None, environ=None, log=None):
        from teleop.controllers.side_io import CoreRequests, SideSensing

        self.setup = setup
        self.side = setup.node.side
        self.period_ns = setup.period_ns
        self.clock = clock or MonotonicClock()
        self.log = log or sys.stderr
        self.notifier = Notifier(os.environ if environ is None else environ)
        self.core, self.model = build_core(setup)
        self.state_enum = type(self.core.state)
        self.requests = CoreRequests()
        self._sensing_cls = SideSensing
        self._engage = self.side == "master" and setup.node.engage == "auto"
        self._stop_requested = False
        self._reset_requested = False
        self._stop_cycles_left: int | None = None
        self._stop_hold_cycles = max(1, round(setup.node.stop_hold_ms * 1e6 / self.period_ns))
        self._overrun_bound = setup.node.overrun_fault_cycles
        self._overrun_reported = False
        self.run_report = NodeRun(self.side, str(setup.recording_path))
        self.recorder = None
        self.endpoint = None
        self._link_discarded = 0  # datagrams queued on the link's socket before the loop's first cycle
        self._live_url: str | None = None  # the live view's ws:// address once the recorder serves it
        # the link's success rate when the stop was asked for: the last 100 cycles of the run itself (during the
        # stop's hold the peer, stopping too, may fall silent first)
        self._success_rate_at_stop: float | None = None
        self.hw: RobotHardware | None = None
        self.camera_head = None  # rt/node_camera_head.NodeCameraHead: the slave's [hardware.camera_head]
        self.trackers = None  # master: NodeTrackers when its hardware file configures a tracker
        self.loop: FixedRateLoop | None = None
        self._cycle = 0
        self._last_deadline_ns: int | None = None  # the deadline of the last step (_step)
        self._fields: _RecordFields | None = None
        self._error_keys: tuple[str, ...] | None = None
        self._sensing = None
        self._state = None
        self._previous_signals = {}
        self.phases = CyclePhases()  # where each step's time goes (report: loop.phases)

    # --- signals ---------------------------------------------------------------------------------------
    def request_stop(self, *_):
        """SIGTERM/SIGINT: the core goes to STOPPING at the next cycle (safe from a signal handler)."""
        self._stop_requested = True

    def request_reset(self, *_):
        """SIGUSR1: leave FAULT for READY at the next cycle (the hardware's faults are cleared with it)."""
        self._reset_requested = True

    def _install_signals(self):
        for s in (signal.SIGTERM, signal.SIGINT):
            self._previous_signals[s] = signal.signal(s, self.request_stop)
        self._previous_signals[signal.SIGUSR1] = signal.signal(signal.SIGUSR1, self.request_reset)

    def _restore_signals(self):
        for s, h in self._previous_signals.items():
            signal.signal(s, h)
        self._previous_signals.clear()

    # --- start-up ------------------------------------------------------------------------------------
    def _say(self, line: str) -> None:
        print(f"teleop {self.side}: {line}", file=self.log, flush=True)

    def _check_addresses(self) -> None:
        """The link's and the live view's addresses bound and released before anything starts: one taken (another
        node, a test's socket) or not this host's is one error line naming its key or option, with nothing to
        stop (the recorder process, which serves the live view, would find out only once forked)."""
        from teleop.link.config import check_bind
        from teleop.rt.recorder import check_live

        setup = self.setup
        check_bind(setup.link, self.side, setup.link_path)
        if setup.live is not None:
            check_live(setup.live, setup.live_source)

    def _link_endpoint(self):
        from teleop.link.config import bind_error
        from teleop.link.endpoint import LinkEndpoint

        tx, rx = (TYPE_COMMAND, TYPE_FEEDBACK) if self.side == "master" else (TYPE_FEEDBACK, TYPE_COMMAND)
        link = self.setup.link
        try:
            return LinkEndpoint(link.bind, link.peer, LinkSession(tx, rx, link.tagger))
        except OSError as exc:  # taken since _check_addresses: the same error (the recorder is stopped after it)
            raise bind_error(self.setup.link_path, self.side, link.bind, exc) from None

    def _start(self):
        from teleop.rt.recorder import Recorder, live_url, parse_live

        setup = self.setup
        rec = setup.node.recording
        self._check_addresses()
        setup.recording_path.parent.mkdir(parents=True, exist_ok=True)
        self.recorder = Recorder(self.core.schema, setup.recording_path, capacity=rec.ring_cycles,
                                 black_box_cycles=rec.black_box_cycles, live=setup.live).start()
        if self.recorder.live_port is not None:
            self._live_url = live_url(parse_live(setup.live)[0], self.recorder.live_port)
            self._say(f"live view on {self._live_url}")
        self.endpoint = self._link_endpoint()
        self.session = self.endpoint.session
        self.hw = RobotHardware.from_config(setup.hardware, self.model,
                                            jump_slack_s=setup.node.encoder_jump_slack_ms * 1e-3)
        if setup.hardware.camera_head is not None:
            from teleop.rt.node_camera_head import NodeCameraHead

            self.camera_head = NodeCameraHead(setup.hardware.camera_head, self.period_ns, self.core.loss)
        if self.side == "master":
            from teleop.rt.node_trackers import NodeTrackers

            trackers = NodeTrackers(setup.hardware, setup.side_config.elbow)
            if trackers.present:
                trackers.open()
                self.trackers = trackers
                self._say("trackers listening: " + ", ".join(f"{n} on {h}:{p}"
                                                             for n, (h, p) in trackers.addresses().items()))

    def _activate(self) -> None:
        """The core configured at the pose measured now, the hardware activated, READY=1: the loop's first
        cycle follows within one period."""
        hw, link, period = self.hw, self.setup.link, self.period_ns
        zeros = np.zeros(hw.n)
        t = self.clock.now_ns()
        for _ in range(2):  # off commands first: they feed (and re-arm) a device watchdog
            hw.write(t, period, zeros)
            t += period
            self.clock.sleep_until(t)
            t = self.clock.now_ns()
            reading = hw.read(t, period)
        if hw.error is not None:
            from teleop.errors import HardwareError

            raise HardwareError(f"hardware fault during start-up: {fault_text(hw)}")
        self._sensing = self._sensing_cls(t_ns=reading.t_ns, q_rad=reading.q_rad,
                                          wrench_sensor=reading.wrench_sensor, powered=reading.powered,
                                          sample_t_ns=reading.sample_t_ns or reading.t_ns)
        self.core.configure(self._sensing)
        hw.activate()
        self._link_discarded = self.endpoint.discard_pending()  # sent while this side started up: stale
        if self.camera_head is not None:
            self.camera_head.activate()
        self._state = self.core.state
        self.run_report.state_change(0, reading.t_ns, self._state.name, "hardware active, core configured")
        self.notifier.ready(f"{self._state.name}: hardware active ({hw.cfg.transport}), link "
                            f"{link.bind[0]}:{self.endpoint.local[1]} -> {link.peer[0]}:{link.peer[1]}"
                            + (f", live view {self._live_url}" if self._live_url else ""))
        self._say(f"hardware active ({hw.cfg.transport}, {hw.n} joints), link {link.bind[0]}:"
                  f"{self.endpoint.local[1]} -> {link.peer[0]}:{link.peer[1]}, recording {self.setup.recording_path}")

    # --- one cycle -----------------------------------------------------------------------------------
    def _step(self, deadline_ns: int, wake_ns: int) -> None:
        t0 = _phase_ns()
        t, period, hw, req = wake_ns, self.period_ns, self.hw, self.requests
        sensing = self._sensing
        try:
            reading = hw.read(t, period)
        except Exception as exc:  # noqa: BLE001 - a driver that raises is a fault, never a crash (DESIGN.md 8)
            reading = None
            req.fault = f"HAL read raised {type(exc).__name__}: {exc}"
            sensing.t_ns = t
        else:
            sensing.t_ns, sensing.q_rad, sensing.wrench_sensor = t, reading.q_rad, reading.wrench_sensor
            sensing.sample_t_ns = reading.sample_t_ns or t  # the angles' own time: a read without new ones keeps it
            sensing.powered = reading.powered
            sensing.fault = fault_text(hw) if hw.error is not None else ""
        t1 = _phase_ns()
        packet = self.endpoint.poll(t)
        command = None if packet is None else packet.payload
        t2 = _phase_ns()
        if self.camera_head is not None:
            head_fault = self.camera_head.step(t, command)
            if head_fault and not sensing.fault:  # a device of the slave: it faults the node as the HAL's do
                sensing.fault = f"camera head {head_fault}"
        miss = self.loop.stats.miss_run
        if miss > self._overrun_bound and not self._overrun_reported:
            self._overrun_reported = True
            req.fault = f"overrun: {miss} deadlines missed in a row (node.overrun_fault_cycles = {self._overrun_bound})"
        if self._stop_requested:
            if not req.stop:
                self._success_rate_at_stop = self.session.stats.success_rate
            req.stop = True
        elif self._reset_requested:
            self._reset_requested = False
            self._reset(req)
        req.engage = self._engage
        req.round_trip_ns = self.session.stats.newest_rtt_ns  # the master's force filter follows it
        # deadlines since the last step: after missed ones the slave differences its reference over all of them
        last, self._last_deadline_ns = self._last_deadline_ns, deadline_ns
        req.periods = max(1, (deadline_ns - last) // period) if last is not None else 1
        if self.trackers is not None:
            self.trackers.step(t, period, req)
        t3 = _phase_ns()
        out = self.core.step(sensing, command, req)
        t4 = _phase_ns()
        req.fault = ""
        req.reset = False
        try:
            apply_power(hw, out.power)
            hw.write(t, period, out.tau_nm)
        except Exception as exc:  # noqa: BLE001 - handed to the core next cycle; the write commanded nothing
            req.fault = f"HAL write raised {type(exc).__name__}: {exc}"
        t5 = _phase_ns()
        self._send(t, out)
        self.session.stats.energy.update(self.core.passivity_energies())  # the layer's energies, link statistics
        t6 = _phase_ns()
        self._record(deadline_ns, t, out, reading)
        if out.event or out.state != self._state:
            self._state_changed(t, out)
        self.notifier.watchdog_due(t)
        if req.stop:  # the hold counts from the request, whatever state the core stops from
            if self._stop_cycles_left is None:
                self._stop_cycles_left = self._stop_hold_cycles
            self._stop_cycles_left -= 1
            if self._stop_cycles_left <= 0:
                self.loop.stop()
        self._cycle += 1
        self.phases.add(t0, t1, t2, t3, t4, t5, t6, _phase_ns())

    def _reset(self, req) -> None:
        """A reset asked for (SIGUSR1): the core leaves FAULT, the hardware its ERROR, the overrun bound is armed
        again; a fault that persists comes back in the next reads (not real-time: rare, and asked for)."""
        from teleop.drivers.robot_hardware import HardwareState

        req.reset = True
        if self.hw.state == HardwareState.ERROR:
            self.hw.reset()
        if self.camera_head is not None:
            self.camera_head.reset()
        self._sensing.fault = ""
        self._overrun_reported = False
        self._say("reset requested (SIGUSR1)")

    def _send(self, t: int, out) -> None:
        m, session = out.message, self.session
        if self.side == "master":
            v = m.twist_master
            buf = session.encode_command(t, out.link_code, m.p_master_m, m.quat_master, v[:3], v[3:], m.psi_rad,
                                         m.engage, m.quat_head, m.energy_in_j)
        else:
            buf = session.encode_feedback(t, out.link_code, m.wrench_n, m.p_tool_m, m.quat_tool, m.p_compliant_m,
                                          m.quat_compliant, out.status, m.energy_in_j)
        self.endpoint.send_bytes(buf)

    def _record(self, deadline_ns: int, t: int, out, reading) -> None:
        f = self._fields
        if f is None or f.record is not out.record:  # the core's record buffer: views made once
            f = self._fields = _RecordFields(out.record, self.side)
        stats = self.session.stats
        f.cycle[...] = self._cycle
        f.t_ns[...] = t
        f.lateness[...] = t - deadline_ns
        f.overruns[...] = self.loop.stats.overruns
        f.rtt[...] = stats.newest_rtt_ns
        f.received[...] = stats.accepted
        f.lost[...] = stats.lost
        f.rejected[...] = sum(stats.rejected.values())
        if reading is not None:
            f.drive_status[...] = reading.amp_status
            counters = reading.counters.maps[-1]  # the transport's own dict (a ChainMap lookup costs 3 us a key)
            keys = self._error_keys
            if keys is None:
                keys = self._error_keys = tuple(k for k in _ERROR_COUNTERS if k in counters)
            f.bus_errors[...] = sum([counters[k] for k in keys])
            f.sensor_frame[...] = self.hw.jr3_frame_counter
            f.current[...] = self.hw.current_command_a
        if self.camera_head is not None:
            self.camera_head.record_into(out.record)
        f.work[...] = self.clock.now_ns() - deadline_ns
        self.recorder.push(out.record)

    def _state_changed(self, t: int, out) -> None:
        state = out.state
        event = out.event or f"{self._state.name} -> {state.name}"
        self._state = state
        self.run_report.state_change(self._cycle, t, state.name, event)
        self._say(event)
        self.notifier.status(f"{state.name}: {event}"[:400])
        if state == self.state_enum.FAULT:
            self.recorder.fault(event, self._cycle)
        elif state == self.state_enum.STOPPING:
            self.notifier.stopping(f"STOPPING: {event}"[:400])

    def _recorder_priority(self, rt) -> None:
        """While the loop runs SCHED_FIFO, the recorder runs at node.recording.fifo_priority (below it, out of the
        fair class); a warning in the real-time report where that is not permitted."""
        from teleop.rt.realtime import set_process_fifo

        priority = self.setup.node.recording.fifo_priority  # below the loop's (checked at load)
        if rt.fifo_priority is None or priority == 0 or self.recorder.pid is None:
            return
        warning = set_process_fifo(self.recorder.pid, priority)
        if warning is not None:
            rt.warnings.append(f"recorder: {warning}")

    # --- the whole run -------------------------------------------------------------------------------
    def run(self) -> NodeRun:
        """Start up, run until stopped (signal, duration), stop safely; the report. HardwareError when the
        hardware does not come up (the recorder and sockets are released all the same)."""
        from teleop.rt.realtime import restore_normal_scheduling, setup_realtime

        self._install_signals()
        rt = None
        try:
            self._start()
            self.loop = FixedRateLoop(self._step, self.period_ns, self.clock)
            # before the devices are reached: its gc.collect and mlockall take long enough (hundreds of ms) for
            # an arm whose amplifiers are off to sag between its first reading and power
            rt = setup_realtime(self.setup.realtime)
            self._recorder_priority(rt)
            self.run_report.realtime = rt.as_dict()
            if rt.warning_line():
                self._say(f"warning: {rt.warning_line()}")
            try:
                if self.camera_head is not None:  # its drives' set-up first: nothing waits between power and loop
                    self.camera_head.configure(self.clock, int(self.setup.node.startup_timeout_ms * 1e6),
                                               lambda: self._stop_requested)
                wait_for_positions(self.hw, self.clock, self.period_ns,
                                   int(self.setup.node.startup_timeout_ms * 1e6), lambda: self._stop_requested)
            except StartupStopped as exc:  # asked to stop before anything moved: a clean end (exit 0)
                self._say(str(exc))
                return self.run_report
            if self._stop_requested:
                return self.run_report
            self._activate()
            cycles = None
            if self.setup.duration_s is not None:
                cycles = max(1, round(self.setup.duration_s * 1e9 / self.period_ns))
            if not self._stop_requested:
                try:
                    self._run_loop(cycles)
                except Exception as exc:  # noqa: BLE001 - the runner's boundary: a fault, never a dropped arm
                    self._loop_raised(exc)
        finally:
            self._shutdown(rt, restore_normal_scheduling)
        return self.run_report

    def _loop_raised(self, exc: Exception) -> None:
        """A cycle raised (a bug, not a device): the amplifiers go off at once (_shutdown), the reason is the
        run's fault, logged in one line with the traceback after it, and the black box is written."""
        import traceback

        reason = f"the {self.side} cycle raised {type(exc).__name__}: {exc}"
        self._state = self.state_enum.FAULT
        self.run_report.state_change(self._cycle, self.clock.now_ns(), "FAULT", reason)
        self._say(f"FAULT: {reason}")
        traceback.print_exc(file=self.log)
        self.notifier.status(f"FAULT: {reason}"[:400])
        self.recorder.fault(reason, max(0, self._cycle - 1))

    def _run_loop(self, cycles: int | None) -> None:
        loop = self.loop
        if cycles is not None:
            loop.run(cycles)
            if self._stop_cycles_left is None or self._stop_cycles_left > 0:
                self._stop_requested = True  # the duration is over: the same safe stop as SIGTERM
                loop.run()  # returns at once if the stop's hold has ended
        else:
            loop.run()

    def _shutdown(self, rt, restore) -> None:
        report = self.run_report
        if self._state is not None and self._state != self.state_enum.STOPPING and self.loop is not None:
            self.notifier.stopping(f"STOPPING: loop ended in {self._state.name}")
        if self.hw is not None:
            report.hardware = {"state_at_stop": self.hw.state.value, "error": fault_text(self.hw) or None,
                               "counters": dict(self.hw.counters)}
            power_down(self.hw)
        if self.camera_head is not None:  # its drives disabled first: the figures take a moment to compute
            self.camera_head.close(self.clock.now_ns())
            report.camera_head = self.camera_head.summary()
        if self.trackers is not None:
            report.trackers = self.trackers.summary()
            self.trackers.close()
        if self.endpoint is not None:
            link = self.session.stats.summary()
            report.link = link | {"discarded_at_start": self._link_discarded, "success_rate_at_end": link["success_rate"]}
            if self._success_rate_at_stop is not None:
                report.link["success_rate"] = round(self._success_rate_at_stop, 4)
            if self._cycle == 0:  # no cycle, no share of cycles: 0.0 would read as a link that lost everything
                report.link["success_rate"] = report.link["success_rate_at_end"] = None
            self.endpoint.close()
        if self.loop is not None:
            report.loop = self.loop.stats.as_dict() | {"phases": self.phases.summary()}
        if self.recorder is not None:
            report.recording = self.recorder.stop(timeout_s=RECORDER_STOP_TIMEOUT_S)
        if rt is not None:
            restore(rt)
        self.notifier.close()
        self._restore_signals()
        report.final_state = None if self._state is None else self._state.name
        report.stop_requested = self._stop_requested
        report.ended_ns = time.monotonic_ns()
