"""The master's core: its whole per-cycle behaviour around MasterPipeline (DESIGN.md section 2, section 8).

Each cycle (besides side_core.py's state machine): the newest valid feedback is kept; the displayed wrench is the
last valid feedback's h_r times the loss policy's gain while the operator engages (fading to zero as the link
ages, none from the safe stop on), zero otherwise; the command to the slave is the admittance's reference pose and
twist with the operator's engage, psi and head orientation. ENGAGED while the operator engages and the feedback
link is not lost. The safe state displays no force and damps the handle (safe_state.py); the command then carries
the measured handle pose with engage off, so that the slave holds.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from teleop.controllers.link_loss import LOST, LossPolicy
from teleop.controllers.master_params import MasterConfig
from teleop.controllers.master_pipeline import MasterPipeline
from teleop.controllers.messages import CommandMessage
from teleop.controllers.passivity_telemetry import passivity_channel, passivity_values
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.side_core import ZERO6, ZERO6_FLOATS, SideCore
from teleop.controllers.side_io import CoreOutput, CoreRequests, SideSensing
from teleop.controllers.telemetry_schema import TelemetryChannel, TelemetryField

__all__ = ["MasterCore", "CoreOutput"]


def master_channels(n: int) -> tuple[tuple[TelemetryChannel, ...], tuple[TelemetryChannel, ...]]:
    """(float64 channels, other channels) of the master's own telemetry; the other channels (codes and bits that
    stay put for thousands of cycles) are recorded on change."""
    f8 = "float64"
    floats = (
        TelemetryChannel("/master/reference", "teleop.MasterReference", (
            TelemetryField("q_ref_rad", f8, (n,), "rad", "joint references of the partitioned IK"),
            TelemetryField("p_ref_m", f8, (3,), "m", "admittance reference position, master base (sent to the slave)"),
            TelemetryField("quat_ref", f8, (4,), "", "admittance reference orientation [w, x, y, z], master base"),
            TelemetryField("twist_ref", f8, (6,), "m/s, rad/s", "reference twist [v, w], master base"),
            TelemetryField("step_fraction", f8, (), "", "the fraction of the admittance's step the reference took"))),
        TelemetryChannel("/master/handle", "teleop.MasterPose", (
            TelemetryField("p_m", f8, (3,), "m", "handle position from the measured joints, master base"),
            TelemetryField("quat", f8, (4,), "", "handle orientation [w, x, y, z], master base"))),
        TelemetryChannel("/master/displayed", "teleop.DisplayedWrench", (
            TelemetryField("wrench_n", f8, (6,), "N, N m", "feedback wrench h_r displayed, master base"),
            TelemetryField("gain", f8, (), "", "the loss policy's display gain (0 while not engaged)")),
            on_change=True),  # zero while not engaged
        replace(passivity_channel("master"), on_change=True),  # constant while the layer is off
    )
    other = (
        TelemetryChannel("/master/link_loss", "teleop.MasterLinkLoss", (
            TelemetryField("age_cycles", "int32", (), "cycles", "age of the newest valid feedback"),
            TelemetryField("code", "uint8", (), "", "freshness code: 0 ok, 1 holding, 2 damping, 3 lost"),
            TelemetryField("fresh", "bool", (), "", "a valid feedback arrived this cycle")), on_change=True),
        TelemetryChannel("/master/admittance", "teleop.AdmittanceStatus", (
            TelemetryField("in_wall", "uint8", (), "", "bit i: the reference is beyond the workspace wall on axis i"),
            TelemetryField("clipped", "uint32", (), "", "MasterOutput.clipped bits")), on_change=True),
        OPERATOR_CHANNEL,
    )
    return floats, other


# What the master sends of the operator's trackers, as sent (the command's psi and quat_head, NaN where it sends
# none), and when the tracker sampled the head: the start of the head-motion-to-photon latency (teleop demo)
OPERATOR_CHANNEL = TelemetryChannel("/master/operator", "teleop.OperatorSent", (
    TelemetryField("psi_sent_rad", "float64", (), "rad", "psi in the command (NaN: none sent, the slave holds its psi)"),
    TelemetryField("psi_held", "bool", (), "", "that psi is the one sent before, held: the operator's elbow near a "
                   "swivel singularity (false when none is sent)"),
    TelemetryField("quat_head", "float64", (4,), "", "head orientation in the command [w, x, y, z], master base "
                   "(NaN: none sent, the camera head holds)"),
    TelemetryField("head_sample_ns", "int64", (), "ns", "the tracker's time stamp of that head orientation "
                   "(its clock; 0: none sent)")))


class MasterCore(SideCore):
    """MasterPipeline with the state machine, the loss policy and the feedback, one object. loss: the graded
    reaction to lost feedback (default: cfg.link_loss)."""

    side = "master"

    def __init__(self, cfg: MasterConfig, model: RobotModel, loss: LossPolicy | None = None):
        self.cfg = cfg
        self.pipeline = MasterPipeline(cfg, model)
        floats, other = master_channels(model.n)
        s = cfg.safe_state
        super().__init__(model, cfg.loop.period_ns, cfg.link_loss if loss is None else loss,
                         cfg.joint_control.velocity_cutoff_hz, floats, other, 0.0, s.damping_n_m_s_per_rad,
                         hold_time_constant_s=s.damping_time_constant_s)
        # the record's header, float block, link loss, admittance status and operator channels: one pack_into
        self._packer = self._record_packer(
            "/master/link_loss:age_cycles", "/master/link_loss:code", "/master/link_loss:fresh",
            "/master/admittance:in_wall", "/master/admittance:clipped", "/master/operator:psi_sent_rad",
            "/master/operator:psi_held", "/master/operator:quat_head", "/master/operator:head_sample_ns")
        self._amp = model.limits.amp_per_torque_nm
        self._current_limit = model.limits.current_a

    @property
    def displayed_feedback(self) -> np.ndarray:
        """The last valid feedback's wrench h_r (6,) [N, N m], master base (zero before any)."""
        return ZERO6 if self.peer is None else self.peer.wrench_n

    def _anchor(self, q: np.ndarray) -> None:
        self.pipeline.reset(q)

    def _handle(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        kin = self.pipeline.kinematics
        p, q_rot = kin.split(q)
        return p, kin.handle_quaternion(q_rot)

    def _run(self, sensing: SideSensing, q, dq, requests: CoreRequests):
        engage = requests.engage
        gain = self.freshness.gain if engage else 0.0
        feedback = ZERO6 if self.peer is None else self.peer.wrench_n  # displayed_feedback
        pipeline = self.pipeline
        layer = pipeline.passivity
        layer.set_round_trip(requests.round_trip_ns)
        out = pipeline.step(q, dq, sensing.wrench_sensor, feedback, gain)
        psi, head = requests.psi_rad, requests.quat_head
        age = self.freshness.age_cycles
        packer, at = self._packer
        reference = out.reference_floats  # p_ref, quat_ref, then the twist [v, w]
        packer.pack_into(self._bytes, at, self.cycle, sensing.t_ns, *out.q_ref_floats, *reference,
                         out.step_fraction, *out.p_handle_m.tolist(),
                         *out.quat_handle.tolist(), *_gained(feedback, gain), gain,
                         *passivity_values("master", layer), *q.tolist(), *dq.tolist(), *out.current_a.tolist(),
                         *out.wrench_operator.tolist(), age, self._link_code, age == 0, out.in_wall, out.clipped,
                         *(_NO_OPERATOR if psi is None and head is None else
                           _operator_values(psi, head, requests.head_sample_ns, requests.psi_held)))
        # the twist from the floats: np.array of six floats costs less than concatenating the two arrays
        message = CommandMessage(out.p_ref_m, out.quat_ref, psi, engage, np.array(reference[7:]), head,
                                 np.array(layer.observer.energy_in_j))  # energy_in_array(), without its call
        engaged = engage and self._link != LOST
        why = "engaged" if engaged else ("feedback link lost" if engage else "operator released")
        return out.torque_nm, message, 0, engaged, why

    def _safe_message(self, q, tau, dq):
        p_h, quat_h = self._handle(q)
        current = np.clip(tau * self._amp, -self._current_limit, self._current_limit)
        w = self._sensor_wrench()
        wrench = ZERO6 if w is None else self.pipeline.sensor_wrench_to_world(q, w)
        layer = self.pipeline.passivity  # idle in the safe state: no force displayed, no power at the port
        layer.damping[:] = [0.0] * 6
        layer.shaping.reset()
        layer.dissipated_power_w = 0.0
        q_f, p_f, quat_f = q.tolist(), p_h.tolist(), quat_h.tolist()
        age = self.freshness.age_cycles
        packer, at = self._packer
        packer.pack_into(self._bytes, at, self.cycle, self._sensing.t_ns, *q_f, *p_f, *quat_f, *ZERO6_FLOATS, 0.0,
                         *p_f, *quat_f, *ZERO6_FLOATS, 0.0, *passivity_values("master", layer), *q_f, *dq.tolist(),
                         *current.tolist(), *wrench.tolist(), age, self._link_code, age == 0, 0, 0, *_NO_OPERATOR)
        return CommandMessage(p_h, quat_h, None, False, ZERO6, None, layer.observer.energy_in_array()), 0


_NO_HEAD = (math.nan,) * 4 + (0,)  # quat_head and head_sample_ns when none is sent


def _gained(feedback: np.ndarray, gain: float) -> list:
    """The values of feedback * gain (the wrench displayed before the passivity layer) as floats. The pipeline
    refused a non-finite feedback before, so at gain 1 the product is the feedback itself: no product per value."""
    return feedback.tolist() if gain == 1.0 else [f * gain for f in feedback.tolist()]


def _operator_values(psi: float | None, head, head_sample_ns: int | None, psi_held: bool) -> tuple:
    """The operator channel's values for the command's psi and quat_head (as sent): NaN for none, psi_held only
    with a psi, the head's sample time 0 without a head or a time."""
    sent = (math.nan if psi is None else psi, psi_held and psi is not None)
    if head is None:
        return sent + _NO_HEAD
    return (*sent, *head, 0 if head_sample_ns is None else head_sample_ns)


_NO_OPERATOR = _operator_values(None, None, None, False)  # neither psi nor a head sent
