"""The slave's core: its whole per-cycle behaviour around SlavePipeline (DESIGN.md section 2, section 8).

Each cycle (besides side_core.py's state machine): the newest valid command is kept and used as the loss policy
says -- as it is while fresh or held, with added joint damping from damping_after_ms, dropped from the safe stop
on (the clutch then holds the pose, and re-anchors at the master's pose when commands and the engage flag come
back: no jump). ENGAGED while the clutch couples the arm to the master. The feedback carries the measured wrench
in the master's base frame, the measured and compliant tool poses and the STATUS_* bits. The safe state holds the
measured joint positions with gravity compensation and high damping (safe_state.py) and sends a zero wrench with
STATUS_FAULT, so that the master displays nothing of it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from teleop.controllers.command_hold import extrapolated
from teleop.controllers.link_loss import LOST, OK, LossPolicy
from teleop.controllers.messages import (
    STATUS_CLIPPED,
    STATUS_ENGAGED,
    STATUS_FAULT,
    STATUS_IK_CONVERGED,
    CommandMessage,
    FeedbackMessage,
)
from teleop.controllers.passivity_telemetry import passivity_channel, passivity_values
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.side_core import ZERO6, ZERO6_FLOATS, SideCore
from teleop.controllers.side_io import CoreOutput, CoreRequests, SideSensing
from teleop.controllers.slave_params import SlaveConfig
from teleop.controllers.slave_pipeline import SlavePipeline
from teleop.controllers.telemetry_schema import TelemetryChannel, TelemetryField

__all__ = ["SlaveCore", "CoreOutput"]


def slave_channels(n: int) -> tuple[tuple[TelemetryChannel, ...], tuple[TelemetryChannel, ...]]:
    """(float64 channels, other channels) of the slave's own telemetry; the other channels (codes and bits that
    stay put for thousands of cycles) are recorded on change."""
    f8 = "float64"

    def pose(topic: str, schema: str, what: str, psi: bool) -> TelemetryChannel:
        fields = (TelemetryField("p_m", f8, (3,), "m", f"{what} position, slave base"),
                  TelemetryField("quat", f8, (4,), "", f"{what} orientation [w, x, y, z], slave base"))
        if psi:
            fields += (TelemetryField("psi_rad", f8, (), "rad", f"{what} elbow swivel angle"),)
        return TelemetryChannel(topic, schema, fields)

    floats = (
        TelemetryChannel("/slave/reference", "teleop.SlaveReference", (
            TelemetryField("q_d_rad", f8, (n,), "rad", "joint positions of configuration control"),)),
        pose("/slave/tool", "teleop.PoseSwivel", "measured tool", True),
        pose("/slave/desired", "teleop.PoseSwivel", "desired tool (the master's pose through the clutch)", True),
        pose("/slave/compliant", "teleop.SlavePose", "compliant tool (impedance)", False),
        TelemetryChannel("/slave/feedback", "teleop.FeedbackWrench", (
            TelemetryField("wrench_n", f8, (6,), "N, N m", "h_r sent to the master, master base"),)),
        replace(passivity_channel("slave"), on_change=True),  # constant while the layer is off
    )
    other = (
        TelemetryChannel("/slave/link_loss", "teleop.SlaveLinkLoss", (
            TelemetryField("age_cycles", "int32", (), "cycles", "age of the newest valid command"),
            TelemetryField("code", "uint8", (), "", "freshness code: 0 ok, 1 holding, 2 damping, 3 lost"),
            TelemetryField("fresh", "bool", (), "", "a valid command arrived this cycle"),
            TelemetryField("damping_n_m_s_per_rad", f8, (), "N m s/rad", "joint damping added by the loss policy")),
            on_change=True),
        TelemetryChannel("/slave/status", "teleop.SlaveStatus", (
            TelemetryField("status", "uint32", (), "", "STATUS_* bits of the feedback"),
            TelemetryField("clipped", "uint32", (), "", "SlaveOutput.clipped bits")), on_change=True),
    )
    return floats, other


class SlaveCore(SideCore):
    """SlavePipeline with the state machine, the loss policy and the feedback, one object. loss: the graded
    reaction to lost commands (default: cfg.link_loss)."""

    side = "slave"

    def __init__(self, cfg: SlaveConfig, model: RobotModel, loss: LossPolicy | None = None,
                 velocity_cutoff_hz: float | None = None, device_channels: tuple[TelemetryChannel, ...] = ()):
        """device_channels: channels of devices beside the arm that the wrapper fills (the camera head's)."""
        self.cfg = cfg
        self.pipeline = SlavePipeline(cfg, model)
        floats, other = slave_channels(model.n)
        other = other + tuple(device_channels)
        s = cfg.safe_state
        cutoff = cfg.stiffness_control.velocity_cutoff_hz if velocity_cutoff_hz is None else velocity_cutoff_hz
        super().__init__(model, cfg.loop.period_ns, cfg.link_loss if loss is None else loss, cutoff, floats, other,
                         s.stiffness_n_m_per_rad, s.damping_n_m_s_per_rad, hold_damping_ratio=s.damping_ratio)
        # the record's header, float block, link loss and status channels: one pack_into
        self._packer = self._record_packer(
            "/slave/link_loss:age_cycles", "/slave/link_loss:code", "/slave/link_loss:fresh",
            "/slave/link_loss:damping_n_m_s_per_rad", "/slave/status:status", "/slave/status:clipped")
        self._extrapolate_hold = self.loss.extrapolate_hold
        self._amp = model.limits.amp_per_torque_nm
        self._current_limit = model.limits.current_a

    def _anchor(self, q: np.ndarray) -> None:
        self.pipeline.reset(q)

    def _run(self, sensing: SideSensing, q, dq, requests: CoreRequests):
        link = self._link
        lost = link == LOST
        command = None if lost else self.peer
        fresh = self.freshness
        held = link != OK  # a fresh command (the usual cycle) is neither held nor damped: no property read
        if held and command is not None and self._extrapolate_hold:
            hold = fresh.hold_cycles
            if hold:  # a late command: carried on by its twist, not standing still (command_hold.py)
                command = extrapolated(command, hold * self.dt)
        damping = self.loss.damping_n_m_s_per_rad * (fresh.damping_gain if held else 0.0)
        pipeline = self.pipeline
        out = pipeline.step(q, dq, sensing.wrench_sensor, command, damping, requests.periods)
        engaged = pipeline.clutch.engaged
        status = ((STATUS_ENGAGED if engaged else 0) | (STATUS_IK_CONVERGED if out.ik_converged else 0)
                  | (STATUS_CLIPPED if out.clipped else 0))
        layer = pipeline.passivity
        age = self.freshness.age_cycles
        packer, at = self._packer
        packer.pack_into(self._bytes, at, self.cycle, sensing.t_ns, *out.q_d_rad.tolist(), *out.p_tool_m.tolist(),
                         *out.quat_tool.tolist(), out.psi_rad, *out.p_desired_m.tolist(), *out.quat_desired.tolist(),
                         out.psi_desired_rad, *out.p_compliant_m.tolist(), *out.quat_compliant.tolist(),
                         *out.wrench_feedback.tolist(), *passivity_values("slave", layer), *q.tolist(), *dq.tolist(),
                         *out.current_a.tolist(), *out.wrench_tool_world.tolist(), age, self._link_code, age == 0,
                         damping, status, out.clipped)
        message = FeedbackMessage(out.wrench_feedback, out.p_tool_m, out.quat_tool, out.p_compliant_m,
                                  out.quat_compliant, status, np.array(layer.observer.energy_in_j))  # energy_in_array()
        if engaged:
            why = "engaged by the master"
        else:
            why = "command link lost" if lost else "master released"
        return out.torque_nm, message, status, engaged, why

    def _safe_message(self, q, tau, dq):
        w = self._sensor_wrench()
        p, quat_tool, psi, wrench = self.pipeline.measured(q, ZERO6 if w is None else w)
        current = np.clip(tau * self._amp, -self._current_limit, self._current_limit)
        layer = self.pipeline.passivity  # idle in the safe state: the slave holds, no command at the port
        layer.admittance[:] = [0.0] * 6
        layer.dissipated_power_w = 0.0
        p_f, quat_f = p.tolist(), quat_tool.tolist()
        age = self.freshness.age_cycles
        packer, at = self._packer
        packer.pack_into(self._bytes, at, self.cycle, self._sensing.t_ns, *self.q_hold.tolist(), *p_f, *quat_f, psi,
                         *p_f, *quat_f, psi, *p_f, *quat_f, *ZERO6_FLOATS, *passivity_values("slave", layer),
                         *q.tolist(), *dq.tolist(), *current.tolist(), *wrench.tolist(), age, self._link_code,
                         age == 0, 0.0, STATUS_FAULT, 0)
        return (FeedbackMessage(ZERO6, p, quat_tool, p, quat_tool, STATUS_FAULT, layer.observer.energy_in_array()),
                STATUS_FAULT)
