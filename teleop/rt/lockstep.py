"""The whole telemanipulation system in one process on a virtual clock: both sides' cores, both plants, the
operator, the environment, both JR3s and the link, stepped in lockstep, bit-for-bit repeatable for a seed.

One control cycle k (t = k T), as the two nodes run it (DESIGN.md section 3):
  master: encoders -> q; JR3 -> the hand's wrench; newest feedback from the link; MasterCore.step (velocity
          estimate, loss policy, state machine, MasterPipeline) -> torques -> currents; its command to the link
  slave:  encoders -> q; JR3 -> the tool's wrench on the environment; newest command from the link; SlaveCore.step
          (the loss policy holds, damps and drops the command; SlavePipeline) -> torques -> currents; its
          feedback (measured wrench, tool and compliant poses, status) to the link
  link:   each direction carries the encoded packets of teleop/link/packets.py, and each side checks what it
          receives with the LinkSession a node runs (tag, sequence, statistics)
  plants: `substeps` sub-steps each with the currents held; the operator's wrench on the handle is evaluated
          once per cycle and held over them; the environment acts on the tool at every sub-step of the cycles in
          which the tool can reach an object (Environment.prepare_step; otherwise there is no wrench), and each
          JR3 model is fed the true wrench of each sub-step at its own 8 kHz (a cycle's samples at once).
Nothing sleeps; nothing reads a clock. The hand's mass rides on the handle body of the master plant; its
inertia enters the master JR3's reading (the sensor sits between hand and handle).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from teleop.controllers import quaternion as quat
from teleop.controllers.master_core import MasterCore
from teleop.controllers.master_params import MasterConfig
from teleop.controllers.models import master_model, slave_model
from teleop.controllers.side_io import CoreRequests, SideSensing
from teleop.controllers.slave_core import SlaveCore
from teleop.controllers.slave_params import SlaveConfig
from teleop.controllers.vector_ops import clip
from teleop.errors import ConfigError, RunAborted, TeleopError
from teleop.link.packets import TYPE_COMMAND, TYPE_FEEDBACK
from teleop.link.session import LinkSession
from teleop.rt.lockstep_elbow import OperatorElbow
from teleop.rt.recording import RunRecords
from teleop.sim_hw.cycle_record import PHASE_CONTACT, PHASE_FREE_SPACE, CycleRecord
from teleop.sim_hw.environment_base import Environment, FreeSpace
from teleop.sim_hw.environment_composite import Composite
from teleop.sim_hw.environment_cone import Cone
from teleop.sim_hw.environment_screw import Screw
from teleop.sim_hw.environment_sponge import Sponge
from teleop.sim_hw.jr3_model import Jr3Model
from teleop.sim_hw.memory_link import MemoryLink
from teleop.sim_hw.operator import Operator, OperatorParams, Waypoint
from teleop.sim_hw.robot_plant import RobotPlant
from teleop.sim_hw.scenario_world import EnvironmentAtTool, HandAtHandle, hand_payload
from teleop.sim_hw.scenarios import CONE_APEX_OFFSET_M, SCREW_HEAD_OFFSET_M, SPONGE_OFFSET_M, Scenario
from teleop.sim_hw.sim_telemetry import master_truth_schema, slave_truth_schema
from teleop.rt.lockstep_hardware import BRING_UP_CYCLES, HalSide, hardware_path, side_hardware
from teleop.sim_hw.sim_config import SimConfig

# the float columns each side records per cycle, in the order _record_master / _record_slave concatenate them,
# and the core's telemetry they come from (the slave's true wrench and screw turns are the runner's)
MASTER_PACKED = ("master_q_rad", "master_q_ref_rad", "master_current_a", "master_p_handle_m", "master_quat_handle",
                 "master_p_ref_m", "master_quat_ref", "master_wrench_operator", "master_wrench_displayed",
                 "master_passivity_energy_j", "master_passivity_dissipated_w", "t_s")
SLAVE_PACKED = ("slave_q_rad", "slave_q_d_rad", "slave_current_a", "slave_p_tool_m", "slave_quat_tool",
                "slave_p_desired_m", "slave_quat_desired", "slave_p_compliant_m", "slave_quat_compliant",
                "slave_wrench_measured", "slave_wrench_true", "slave_psi_rad", "slave_psi_desired_rad",
                "slave_passivity_energy_j", "slave_passivity_dissipated_w", "slave_passivity_drift", "env_screw_turns")
MASTER_FROM_CORE = ("/master/joint_state:q_rad", "/master/reference:q_ref_rad", "/master/joint_state:current_a",
                    "/master/handle:p_m", "/master/handle:quat", "/master/reference:p_ref_m",
                    "/master/reference:quat_ref", "/master/wrench:force_n", "/master/wrench:torque_nm",
                    "/master/displayed:wrench_n", "/master/passivity:observed_j",
                    "/master/passivity:dissipated_power_w")
SLAVE_FROM_CORE = ("/slave/joint_state:q_rad", "/slave/reference:q_d_rad", "/slave/joint_state:current_a",
                   "/slave/tool:p_m", "/slave/tool:quat", "/slave/desired:p_m", "/slave/desired:quat",
                   "/slave/compliant:p_m", "/slave/compliant:quat", "/slave/wrench:force_n", "/slave/wrench:torque_nm",
                   "/slave/tool:psi_rad", "/slave/desired:psi_rad", "/slave/passivity:observed_j",
                   "/slave/passivity:dissipated_power_w", "/slave/passivity:drift")
_NO_REQUESTS = CoreRequests()  # the slave's wrapper asks nothing in a normal cycle


@dataclass(frozen=True)
class StartPoses:
    p_handle_m: np.ndarray  # master base
    quat_handle: np.ndarray
    p_tool_m: np.ndarray  # slave base
    quat_tool: np.ndarray


def build_environment(scenario: Scenario, sim: SimConfig, p_tool0: np.ndarray) -> Environment:
    """The scenario's objects, placed relative to the slave tool's start position."""
    x, y, z = p_tool0.tolist()
    parts: list[Environment] = []
    for name in scenario.objects:
        if name == "sponge":
            dx, dy, dz = SPONGE_OFFSET_M
            parts.append(Sponge(replace(sim.sponge, top_center_m=(x + dx, y + dy, z + dz))))
        elif name == "cone":
            dx, dy, dz = CONE_APEX_OFFSET_M
            parts.append(Cone(replace(sim.cone, apex_m=(x + dx, y + dy, z + dz))))
        elif name == "screw":
            dx, dy, dz = SCREW_HEAD_OFFSET_M
            parts.append(Screw(replace(sim.screw, axis_xy_m=(x + dx, y + dy), head_top_z0_m=z + dz)))
        else:
            raise ConfigError(f"scenario {scenario.name!r} names an unknown object {name!r}; "
                              "allowed 'sponge', 'cone', 'screw'")
    if not parts:
        return FreeSpace()
    return parts[0] if len(parts) == 1 else Composite(parts)


def operator_waypoints(scenario: Scenario, start: StartPoses, R_slave_master: np.ndarray, scale: float,
                       quat_slave_master: np.ndarray) -> tuple[Waypoint, ...]:
    """The scenario's intent (tool offsets in the slave frame) as handle waypoints in the master frame:
    the inverse of the clutch's map, so that the slave would follow the script exactly. A scenario with
    intent_frame "master" gives handle offsets in the master frame already."""
    if scenario.intent_frame == "master":
        R_slave_master, scale, quat_slave_master = np.eye(3), 1.0, quat.IDENTITY
    elif scenario.intent_frame != "slave":
        raise ConfigError(f"scenario {scenario.name!r}: intent_frame = {scenario.intent_frame!r}; "
                          "allowed 'slave' or 'master'")
    R_ms = R_slave_master.T
    q_ms = quat.conjugate(quat_slave_master)
    out = []
    for w in scenario.waypoints:
        p = start.p_handle_m + R_ms @ np.array(w.offset_m) / scale
        rot_master = quat.multiply(quat.multiply(q_ms, quat.from_rotation_vector(np.array(w.rotation_rad))),
                                   quat_slave_master)
        q = quat.multiply(rot_master, start.quat_handle)
        out.append(Waypoint(time_s=w.t_s, position_m=tuple(p.tolist()), orientation_wxyz=tuple(q.tolist()),
                            max_push_force_n=w.push_n or 0.0))
    return tuple(out)


class LockstepSimulation:
    """Both sides' cores and their hardware stand-ins; `run(n_cycles)` fills and returns a CycleRecord (the metrics'
    and plots' input) and, beside it, `run_records` (teleop.rt.recording.RunRecords: each core's telemetry record
    and the simulation's truth records of every cycle, what `teleop sim` writes to recording.mcap).

    Nothing of a side's behaviour is here: each half reads its hardware into a SideSensing, hands it with the
    newest valid packet's payload to its core (MasterCore, SlaveCore) and writes the core's torques to the plant
    and its message to the link. A core's state changes (faults above all) are collected in `events` as
    (cycle, side, line); the run goes on in the state the core chose, as a node does."""

    def __init__(self, master_cfg: MasterConfig, slave_cfg: SlaveConfig, sim: SimConfig, scenario: Scenario,
                 vision=None):
        """vision: a rt/vision_sides.py VisionSides (the operator's head and the camera head), or None."""
        if master_cfg.loop.period_ns != slave_cfg.loop.period_ns:
            raise ConfigError(f"master loop.period_ns = {master_cfg.loop.period_ns} and slave loop.period_ns = "
                              f"{slave_cfg.loop.period_ns} differ; the lockstep simulation runs both on one clock")
        self.scenario = scenario
        self.sim = sim
        # sim.actuation_delay_cycles: each side's commands (currents, or torques to the HAL) not yet acting
        self._actuation = {"master": deque(), "slave": deque()}
        self.period_ns = master_cfg.loop.period_ns
        self.period_s = self.period_ns * 1e-9
        self.dt_sub = self.period_s / sim.substeps
        rng = np.random.default_rng(sim.seed)

        link = sim.link
        # config/sim.toml's passivity.enabled switches the layer on both sides, whatever their configs say
        master_cfg = replace(master_cfg, passivity=replace(master_cfg.passivity, enabled=sim.passivity.enabled))
        slave_cfg = replace(slave_cfg, passivity=replace(slave_cfg.passivity, enabled=sim.passivity.enabled))
        try:  # the simulation's [link] overrides each side's loss policy for an experiment
            loss_master, loss_slave = link.policy(master_cfg.link_loss), link.policy(slave_cfg.link_loss)
        except ValueError as exc:
            raise ConfigError(f"sim {exc}") from None
        self.master_core = MasterCore(master_cfg, master_model(master_cfg), loss_master)
        self.slave_core = SlaveCore(slave_cfg, slave_model(slave_cfg), loss_slave, sim.velocity_cutoff_hz)
        self.master = self.master_core.pipeline
        self.slave = self.slave_core.pipeline
        q_m0 = self.master.q_ref.copy()
        q_s0 = self.slave.home_q()
        self.master.reset(q_m0)
        self.slave.reset(q_s0)
        arm = sim.operator
        hal = sim.hardware != "plant"
        hw_m, sock_m = side_hardware("master", sim.hardware, sim.master_faults) if hal else (None, None)
        hw_s, sock_s = side_hardware("slave", sim.hardware, sim.slave_faults) if hal else (None, None)
        for hw, core in ((hw_m, self.master_core), (hw_s, self.slave_core)):
            if hw is not None and tuple(j.name for j in hw.joints) != tuple(j.name for j in core.model.joints):
                raise ConfigError(f"sim.hardware = {sim.hardware!r}: the {hw.side}'s hardware file "
                                  f"{hardware_path(hw.side, sim.hardware)} has other joints than its config")
        offsets = lambda hw: (hw.calibration.encoder_offset_counts or None) if hw is not None else None  # noqa: E731
        self.master_plant = RobotPlant(self.master.model, q_m0, wrench_frame="handle", params=sim.plant,
                                       payload=hand_payload(arm),
                                       encoder_offset_counts=offsets(hw_m))
        self.slave_plant = RobotPlant(self.slave.model, q_s0, wrench_frame="tool", params=sim.plant,
                                      encoder_offset_counts=offsets(hw_s))
        # the drives start carrying gravity, as they do after the nodes' start-up
        for plant, pipe, q0 in ((self.master_plant, self.master, q_m0), (self.slave_plant, self.slave, q_s0)):
            plant.reset(q0, None, pipe.tau / pipe.model.limits.torque_per_amp_nm)

        p_h0, q_rot0 = self.master.kinematics.split(q_m0)
        p_t0, quat_t0, psi_s0 = self.slave.kinematics.forward(q_s0)
        self.start = StartPoses(p_h0, self.master.kinematics.handle_quaternion(q_rot0), p_t0, quat_t0)
        clutch = self.slave.clutch
        self.R_slave_master = clutch.R_sm.copy()
        waypoints = operator_waypoints(scenario, self.start, clutch.R_sm, clutch.scale, clutch.quat_sm)
        self.operator = Operator(OperatorParams(arm=arm, waypoints=waypoints))
        self.hand = HandAtHandle(self.operator, arm, self.master.model, q_m0, self.period_s)
        self.tool = EnvironmentAtTool(build_environment(scenario, sim, p_t0), self.slave.model, q_s0, self.period_s)
        self.elbow = None if scenario.elbow is None else OperatorElbow(scenario, master_cfg, slave_cfg, self.start,
                                                                        psi_s0, sim.seed)

        seeds = rng.integers(0, 2**31, size=4)
        self.jr3_master = Jr3Model(_jr3_params(sim.jr3_master, int(seeds[0]), hw_m))
        self.jr3_slave = Jr3Model(_jr3_params(sim.jr3_slave, int(seeds[1]), hw_s))
        latency = {"delay_ms": link.delay_ms, "jitter_ms": link.jitter_ms, "period_ns": self.period_ns}
        self.link_ms = MemoryLink(link.delay_cycles, link.loss_probability, np.random.default_rng(seeds[2]), **latency)
        self.link_sm = MemoryLink(link.delay_cycles, link.loss_probability, np.random.default_rng(seeds[3]), **latency)
        # both links carry the encoded packets; each side runs the link session a node runs
        self.session_master = LinkSession(TYPE_COMMAND, TYPE_FEEDBACK)
        self.session_slave = LinkSession(TYPE_FEEDBACK, TYPE_COMMAND)
        self.events: list[tuple[int, str, str]] = []  # (cycle, side, the core's line)
        # every cycle's telemetry as the recording holds it (new_record): both cores' records and the truth
        self.run_records: RunRecords | None = None
        self._run_records_of = None
        self.vision = vision  # its master half gives the head orientation, its slave half runs beside the core

        self.cycle = 0
        self._t_sub = 0.0
        self._weight_master = self._weight_slave = None  # the tool's weight on each JR3 (HAL mode only)
        # the whole HAL against the device simulators, or the plants read directly
        self.hal_master = self.hal_slave = None
        if hal:
            try:
                self.hal_master = HalSide(hw_m, sock_m, self.master.model, q_m0, self.master_plant, self.jr3_master,
                                          self._master_period, sim.seed)
                self.hal_slave = HalSide(hw_s, sock_s, self.slave.model, q_s0, self.slave_plant, self.jr3_slave,
                                         self._slave_period, sim.seed)
            except BaseException:
                self.close()
                for sock in (sock_m, sock_s):
                    if sock is not None:
                        sock.close()
                raise
            self._master_sensing, self._slave_sensing = self.hal_master.read, self.hal_slave.read
        else:
            self._master_sensing = lambda t_ns, period_ns: SideSensing(t_ns, self.master_plant.q_measured,
                                                                       self.jr3_master.read().wrench, True)
            self._slave_sensing = lambda t_ns, period_ns: SideSensing(t_ns, self.slave_plant.q_measured,
                                                                      self.jr3_slave.read().wrench, True)
        # each core starts at the pose its encoders read (INIT -> CONFIGURED), then runs once powered
        self.master_core.configure(self._master_sensing(0, self.period_ns))
        self.slave_core.configure(self._slave_sensing(0, self.period_ns))
        # each side's record columns, as views of its core's telemetry record (float64, so the figures are the
        # core's values exactly)
        mc, sc = self.master_core, self.slave_core
        self._master_columns = [mc.floats(name) for name in MASTER_FROM_CORE]
        self._slave_columns = [sc.floats(name) for name in SLAVE_FROM_CORE]
        self._master_link = (mc.record["/master/link_loss:age_cycles"],)
        self._slave_link = (sc.record["/slave/link_loss:age_cycles"],)
        # what only the simulation knows, one record per side filled beside its core's (teleop.sim_hw.sim_telemetry)
        self.truth_schemas = (master_truth_schema(), slave_truth_schema())
        self._truth = [schema.new_record() for schema in self.truth_schemas]
        self._truth_master = tuple(self._truth[0][name] for name in (
            "cycle", "t_ns", "/sim/operator:engage", "/sim/operator:psi_rad", "/sim/operator:swivel_distance_m"))
        self._truth_slave = tuple(self._truth[1][name] for name in (
            "cycle", "t_ns", "/sim/environment:force_n", "/sim/environment:torque_nm", "/sim/slave/tool:p_m",
            "/sim/contact:phase", "/sim/contact:in_contact", "/sim/contact:screw_turns"))
        # (part, its record's bytes) each side copies into the run's record per cycle
        as_bytes = lambda r: r.reshape(1).view(np.uint8)  # noqa: E731
        self._master_parts = (("master", as_bytes(mc.record)), (self.truth_schemas[0].side, as_bytes(self._truth[0])))
        self._slave_parts = (("slave", as_bytes(sc.record)), (self.truth_schemas[1].side, as_bytes(self._truth[1])))

    @property
    def environment(self) -> Environment:
        """The objects at the slave's tool (assignable: a test or an experiment may place its own)."""
        return self.tool.environment

    @environment.setter
    def environment(self, environment: Environment) -> None:
        self.tool.environment = environment

    # --- one control cycle ---------------------------------------------------------------------------------

    def step(self, record: CycleRecord | None = None, row: int = 0) -> None:
        """One control cycle of both sides; with a record, its row `row` is filled."""
        k = self.cycle
        self.master_half(k, record, row)
        self.slave_half(k, record, row)
        self.cycle = k + 1

    def master_half(self, k: int, record: CycleRecord | None = None, row: int = 0) -> None:
        """Cycle k of the master node and its hardware. It depends on the slave only through the link, whose
        delay is at least one cycle, so the two halves of a cycle may run in either order, or at once."""
        t = k * self.period_s
        t_ns = k * self.period_ns
        engaged = self.scenario.engaged(t)
        sensing = self._master_sensing(t_ns, self.period_ns)
        session = self.session_master
        data = self.link_sm.receive(k)
        feedback = session.receive(data, t_ns) if data is not None else None
        session.end_cycle()
        quat_head = self.vision.master.step(t_ns) if self.vision is not None else None
        # the operator's arm: the tracker's datagrams to the master's driver, its psi to the core
        psi = None if self.elbow is None else self.elbow.step(t_ns, self.master_plant.frame_motion()[0])
        held = psi is not None and self.elbow.swivel.held
        out = self.master_core.step(sensing, None if feedback is None else feedback.payload,
                                    CoreRequests(engage=engaged, quat_head=quat_head, psi_rad=psi, psi_held=held,
                                                 head_sample_ns=None if quat_head is None else self.vision.master.sample_ns,
                                                 round_trip_ns=session.stats.newest_rtt_ns))
        m = out.message
        twist = m.twist_master
        session.stats.energy.update(self.master_core.passivity_energies())  # as the node does
        self.link_ms.send(k, bytes(session.encode_command(t_ns, out.link_code, m.p_master_m, m.quat_master, twist[:3],
                                                          twist[3:], m.psi_rad, m.engage, m.quat_head,
                                                          m.energy_in_j)))
        if self.hal_master is not None:  # the plant steps when the devices next advance (begin of cycle k + 1)
            self.hal_master.write(t_ns, self.period_ns, self._delayed("master", out.tau_nm, hal=True), out.power)
        else:
            self._t_sub = t
            self._step_master_plant(self._delayed("master", self._currents(out, self.master.model.limits)))
        if out.event:
            self.events.append((k, "master", out.event))
        if record is not None:
            self._record_master(record, row, t, engaged, feedback is None)

    def slave_half(self, k: int, record: CycleRecord | None = None, row: int = 0) -> None:
        """Cycle k of the slave node and its hardware (see master_half)."""
        t_ns = k * self.period_ns
        sensing = self._slave_sensing(t_ns, self.period_ns)
        session = self.session_slave
        data = self.link_ms.receive(k)
        command = session.receive(data, t_ns) if data is not None else None
        session.end_cycle()
        out = self.slave_core.step(sensing, None if command is None else command.payload, _NO_REQUESTS)
        if self.vision is not None:
            self.vision.slave_cycle(k, t_ns, None if command is None else command.payload)
        m = out.message
        session.stats.energy.update(self.slave_core.passivity_energies())
        self.link_sm.send(k, bytes(session.encode_feedback(t_ns, out.link_code, m.wrench_n, m.p_tool_m, m.quat_tool,
                                                           m.p_compliant_m, m.quat_compliant, out.status,
                                                           m.energy_in_j)))
        if self.hal_slave is not None:
            self.hal_slave.write(t_ns, self.period_ns, self._delayed("slave", out.tau_nm, hal=True), out.power)
        else:
            self._step_slave_plant(self._delayed("slave", self._currents(out, self.slave.model.limits)))
        if out.event:
            self.events.append((k, "slave", out.event))
        if record is not None:
            self._record_slave(record, row, command is None)

    def _delayed(self, side: str, command: np.ndarray, hal: bool = False) -> np.ndarray:
        """What a side's core commanded sim.actuation_delay_cycles cycles ago (the first command until then): the
        plant's currents, or (hal) the torques handed to the HAL. The HAL path has one period of its own (the
        devices answer a cycle's write with the state before the period it drives, read in the next cycle), so
        there one period fewer is added: the knob is the whole delay from a reading to the command answering it
        acting, in either mode. Only the core's command is delayed, never the power: an amplifier that faults or a
        watchdog that trips still stops its motor at once."""
        n = self.sim.actuation_delay_cycles - (1 if hal else 0)
        if n <= 0:
            return command
        line = self._actuation[side]
        line.append(np.array(command, dtype=float))  # a copy: the caller's array is its own
        return line.popleft() if len(line) > n else line[0]

    def _step_master_plant(self, current: np.ndarray) -> None:
        """One control period of the master's plant with the currents held, the operator on the handle (and the
        tool's weight on its JR3 in HAL mode)."""
        self.hand.step(self.master_plant, self.jr3_master, current, self.sim.substeps, self.dt_sub, self._t_sub,
                       self._weight_master)

    def _step_slave_plant(self, current: np.ndarray) -> None:
        """One control period of the slave's plant with the currents held, the environment on the tool."""
        self.tool.step(self.slave_plant, self.jr3_slave, current, self.sim.substeps, self.dt_sub, self._weight_slave)

    # the device simulators' period hooks (PlantRobotIO.step): the currents the amplifiers hold, the tool's weight
    # (t_ns on the devices' clock; before the run's start, the HAL's bring-up, the plants rest and the JR3s read
    # the tool's weight)
    def _master_period(self, current: np.ndarray, weight_sensor: np.ndarray, t_ns: int) -> None:
        self._weight_master = weight_sensor
        t_run_ns = t_ns - BRING_UP_CYCLES * self.period_ns
        if t_run_ns < 0:
            self.jr3_master.step(weight_sensor, self.period_s)
            return
        self._t_sub = t_run_ns * 1e-9  # the period's start
        self._step_master_plant(current)

    def _slave_period(self, current: np.ndarray, weight_sensor: np.ndarray, t_ns: int) -> None:
        self._weight_slave = weight_sensor
        if t_ns < BRING_UP_CYCLES * self.period_ns:
            self.jr3_slave.step(weight_sensor, self.period_s)
            return
        self._step_slave_plant(current)

    def close(self) -> None:
        """Release the HAL's sockets and buses (HAL mode); safe to call twice."""
        for hal in (self.hal_master, self.hal_slave):
            if hal is not None:
                hal.close()
        self.hal_master = self.hal_slave = None

    @staticmethod
    def _currents(out, limits) -> np.ndarray:
        """The motor currents [A] of the core's torques, as the HAL computes them (i = tau / (N eta kt), clipped
        to each joint's limit); none with the amplifiers off."""
        if not out.power:
            return np.zeros_like(out.tau_nm)
        return clip(out.tau_nm * limits.amp_per_torque_nm, -limits.current_a, limits.current_a)

    def _record_master(self, rec, k, t, engaged, lost):
        np.concatenate((*self._master_columns, (t,)), out=self._packed_row(rec, "master", MASTER_PACKED, k))
        rec.engaged[k] = engaged
        rec.link_feedback_age_cycles[k] = self._master_link[0]
        rec.link_lost_feedback[k] = lost
        rec.master_state[k] = self.master_core.state
        if self.elbow is not None:
            self.elbow.record(rec, k)
        if rec is self._run_records_of:
            cycle, t_ns, engage, psi, distance = self._truth_master
            cycle[...], t_ns[...], engage[...] = k, k * self.period_ns, engaged
            elbow = self.elbow
            psi[...] = math.nan if elbow is None else elbow.operator_psi
            distance[...] = math.nan if elbow is None else elbow.swivel.singular_distance_m
            run = self.run_records
            for part, data in self._master_parts:
                run.row(part, k)[:] = data

    def _record_slave(self, rec, k, lost):
        contact = self.tool.in_contact
        turns = self.tool.screw_turns
        c = self._slave_columns
        np.concatenate((*c[:11], self.tool.true_tool_wrench, *c[11:], (turns,)),
                       out=self._packed_row(rec, "slave", SLAVE_PACKED, k))
        rec.link_command_age_cycles[k] = self._slave_link[0]
        rec.link_lost_command[k] = lost
        rec.env_in_contact[k] = contact
        rec.phase[k] = PHASE_CONTACT if contact else PHASE_FREE_SPACE
        rec.slave_state[k] = self.slave_core.state
        if rec is self._run_records_of:
            cycle, t_ns, force, torque, p_tool, phase, in_contact, screw_turns = self._truth_slave
            cycle[...], t_ns[...] = k, k * self.period_ns
            wrench = self.tool.true_tool_wrench
            force[...], torque[...], p_tool[...] = wrench[:3], wrench[3:], self.tool.p_tool_m
            phase[...] = PHASE_CONTACT if contact else PHASE_FREE_SPACE
            in_contact[...], screw_turns[...] = contact, turns
            run = self.run_records
            for part, data in self._slave_parts:
                run.row(part, k)[:] = data

    @staticmethod
    def _packed_row(rec: CycleRecord, group: str, names: tuple[str, ...], k: int) -> np.ndarray:
        """Row k of the record's packed block of `names` (packed here for a record not made by new_record): one
        concatenate fills it."""
        packed = rec.packed.get(group)
        if packed is None or packed[0] != names:
            return rec.pack(group, names)[k]
        return packed[1][k]

    def new_record(self, n_cycles: int, allocate=np.empty) -> CycleRecord:
        """An empty record of n_cycles for this simulation, each side's float columns already packed (so that a
        forked side fills the same blocks), and `run_records` for the same cycles; allocate(shape, dtype) places
        the columns of both."""
        rec = CycleRecord(n_cycles, n_master_joints=self.master.model.n, n_slave_joints=self.slave.model.n,
                          metadata={"scenario": self.scenario.name, "seed": self.sim.seed,
                                    "period_s": self.period_s, "substeps": self.sim.substeps}, allocate=allocate)
        rec.pack("master", MASTER_PACKED)
        rec.pack("slave", SLAVE_PACKED)
        # each core's own telemetry of every cycle, as a node's recorder receives it (core.schema), and the truth
        self.run_records = RunRecords((self.master_core.schema, self.slave_core.schema, *self.truth_schemas),
                                      n_cycles, allocate)
        self._run_records_of = rec
        return rec

    def run(self, n_cycles: int, progress=None) -> CycleRecord:
        """Run n_cycles, recording every one; progress(done, total) is called every 100 cycles if given.
        A simulated device that cannot go on (SimulationError: a plant's state became non-finite) raises
        RunAborted with the record of the cycles before; a core's fault is no abort (see `events`)."""
        rec = self.new_record(n_cycles)
        for i in range(n_cycles):
            side = "master"
            try:  # step(), with the failing side named
                self.master_half(i, rec, i)
                side = "slave"
                self.slave_half(i, rec, i)
            except TeleopError as exc:
                raise RunAborted(side, i, i * self.period_s, str(exc), rec.trim(i)) from None
            self.cycle = i + 1
            if progress is not None and i % 100 == 0:
                progress(i, n_cycles)
        if progress is not None:
            progress(n_cycles, n_cycles)
        return rec

    def faults(self) -> list[dict]:
        """Every transition of a core into FAULT so far: side, t_s and the cause the core named."""
        return [{"side": side, "t_s": round(k * self.period_s, 6), "message": line.split("-> FAULT: ", 1)[1]}
                for k, side, line in self.events if "-> FAULT: " in line]


def _jr3_params(params, seed: int, hw):
    """The simulation's JR3 parameters, with the hardware's full scales when the HAL reads it."""
    if hw is None:
        return replace(params, seed=seed)
    return replace(params, seed=seed, full_scale_force_n=tuple(int(v) for v in hw.jr3.full_scale_force_n),
                   full_scale_moment_dnm=tuple(int(v) for v in hw.jr3.full_scale_moment_dnm))


def cycles_for(duration_s: float, period_s: float) -> int:
    return max(1, int(math.floor(duration_s / period_s + 0.5)))
