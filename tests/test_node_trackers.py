"""The master node reads the operator's trackers: `teleop master --config FILE` as a real process against `teleop
sim-hw master`, a simulated elbow tracker and a simulated HMD tracker sending their datagrams over loopback UDP
from this test's own 1 kHz loop, and the link's slave end (LinkResponder) reading the commands.

The commands' psi follows the simulated operator's swivel angle and their head orientation (FLAG_HEAD) the
scripted head; before the trackers send, after they fall silent and while they send only bad datagrams, the
commands carry neither (the packet's "no psi", "no head" encoding), nothing faults, and the node's report counts
every accepted sample and every dropped datagram by its reason."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

from teleop.controllers.swivel import swivel_angle
from teleop.drivers import elbow_tracker_codec, hmd_codec
from teleop.sim_hw.elbow_tracker_sim import ElbowTrackerSim
from teleop.sim_hw.head_motion import HeadMotion
from teleop.sim_hw.hmd_tracker_sim import HmdTrackerSim
from teleop.sim_hw.operator_arm import ArmGeometry, OperatorArm
from tests.hil_rigs import free_udp_port
from tests.node_rigs import NodeRig

P_WRIST_M = (0.40, 0.0, 0.0)  # the tracked wrist (held still: psi moves by the elbow's swing alone)
P_SHOULDER_M = (0.30, 0.20, 0.30)  # |S-W| 0.37 m: the elbow 0.21 m off the line S-W, far from the singularity
SWING = ((0.0, 0.0), (0.3, 0.0), (2.3, math.radians(40.0)))  # phi [rad] over the tracker phase's time [s]
V_MASTER = (0.0, 0.0, 1.0)  # config/master.toml elbow.reference_vector_slave, no clutch rotation
TIMEOUT_MS = 500  # both trackers' timeout_ms: this loop (it plays the trackers) is not real-time and, beside
# three real-time processes on a slowed 2-core machine, stalls for hundreds of ms at times (seen in CI)
LAG_WINDOW_NS = 500_000_000  # a command may show the operator as he was up to 500 ms ago (that loop's stalls)
GRID_NS = 1_000_000  # the operator's psi and head evaluated every 1 ms for the comparison
NOISE_M = 0.0002  # the tracker's position noise (each coordinate): ~0.1 deg of psi on a 0.21 m elbow radius
PSI_TOLERANCE_DEG = 1.0  # the noise's extremes over some thousand samples and the 1 ms grid's sampling
HEAD_TOLERANCE_DEG = 1.0  # the head pose is sent as f64: only the grid's sampling (< 0.2 deg) remains


class OperatorTrackers:
    """The operator's arm and head and their trackers, sending from the test's loop to the node's ports."""

    def __init__(self, elbow_port: int, hmd_port: int, t0_ns: int):
        self.arm = OperatorArm(ArmGeometry(p_shoulder_m=P_SHOULDER_M), SWING)
        self.elbow_sim = ElbowTrackerSim(self.arm, rate_hz=250.0, noise_m=NOISE_M, seed=15)
        self.motion = HeadMotion("look-around")
        self.hmd_sim = HmdTrackerSim(self.motion, rate_hz=90.0, start_ns=t0_ns)
        self.hmd_sim.open_udp(("127.0.0.1", hmd_port))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.elbow_dest = ("127.0.0.1", elbow_port)
        self.hmd_dest = ("127.0.0.1", hmd_port)
        self.t0_ns = t0_ns
        self.elbow_sent = 0

    def step(self, t_ns: int) -> None:
        rel = t_ns - self.t0_ns
        data = self.elbow_sim.sample(rel, P_WRIST_M)
        if data is not None:
            self.sock.sendto(data, self.elbow_dest)
            self.elbow_sent += 1
        self.hmd_sim.step(t_ns)

    def truth(self, duration_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """The operator's psi (k,) and head (k, 4) at t0 + i GRID_NS, i < k, for the phase's duration."""
        times_s = np.arange(0, duration_ns + GRID_NS, GRID_NS) * 1e-9
        psi = [swivel_angle(*self.arm.points(t, P_WRIST_M), V_MASTER) for t in times_s]
        return np.array(psi), np.array([self.motion.orientation(t) for t in times_s])

    def close(self) -> None:
        self.hmd_sim.close()
        self.sock.close()


def _bad_datagrams() -> dict[str, list[tuple[str, bytes]]]:
    """tracker -> (drop reason, datagram): a wrong length, a corrupted CRC, a well-formed datagram of a bad value."""
    arm = elbow_tracker_codec.pack(elbow_tracker_codec.ArmSample(10**6, 0, elbow_tracker_codec.VALID_ALL,
                                                                 P_SHOULDER_M, (0.3, 0.0, 0.1), P_WRIST_M))
    wild = elbow_tracker_codec.pack(elbow_tracker_codec.ArmSample(10**6 + 1, 0, elbow_tracker_codec.VALID_ALL,
                                                                  P_SHOULDER_M, (math.nan, 0.0, 0.1), P_WRIST_M))
    head = hmd_codec.pack_head_pose(10**6, 0, (0.0, 0.0, 1.0, 0.0))
    buf = bytearray(hmd_codec.HEAD_POSE_SIZE)  # a quaternion of norm 2 behind a valid CRC
    hmd_codec.pack_head_pose_into(buf, 10**6 + 1, 0, (1.0, 1.0, 1.0, 1.0))
    flip = lambda d: d[:-1] + bytes([d[-1] ^ 0xFF])  # noqa: E731
    return {"elbow": [("truncated", arm[:-1]), ("bad_crc", flip(arm)), ("not_finite", wild)],
            "hmd": [("size", head[:-1]), ("bad_crc", flip(head)), ("bad_quaternion", bytes(buf))]}


@pytest.fixture
def rig(tmp_path):
    elbow_port, hmd_port = free_udp_port(), free_udp_port()
    hardware = {"elbow_tracker": {"tracker_host": "127.0.0.1", "local_port": elbow_port, "timeout_ms": TIMEOUT_MS},
                "hmd": {"tracker_host": "127.0.0.1", "local_host": "127.0.0.1", "local_port": hmd_port,
                        "rate_hz": 90.0, "timeout_ms": TIMEOUT_MS}}
    r = NodeRig(tmp_path, "master", hardware=hardware)
    r.ports = (elbow_port, hmd_port)
    yield r
    r.close()


def test_master_commands_carry_the_operators_psi_and_head_and_nothing_when_the_trackers_send_nothing_valid(rig):
    rig.wait_ready()
    responder = rig.responder
    commands: list[tuple[int, float | None, np.ndarray | None]] = []  # (t_ns, psi, quat_head) as received

    def collect(t, packet):  # stamped with the real time: this loop runs late on a loaded machine
        if packet is not None:
            c = packet.payload
            commands.append((time.monotonic_ns(), c.psi_rad, None if c.quat_head is None else np.array(c.quat_head)))

    # phase 1: no tracker has sent yet
    responder.run(0.8, each_cycle=collect)
    silent = list(commands)

    # phase 2: both trackers stream
    commands.clear()
    ops = OperatorTrackers(*rig.ports, t0_ns=time.monotonic_ns())

    def stream(t, packet):
        ops.step(time.monotonic_ns())
        collect(t, packet)

    try:
        responder.run(2.6, each_cycle=stream)
    finally:
        ops.close()
    streaming = list(commands)

    # phase 3: the trackers fall silent; then only bad datagrams, 20 of each kind, one every 10 ms
    commands.clear()
    responder.run(1.4, each_cycle=collect)  # 0.85 s after the timeout: > 50 commands even when this loop is starved
    lost = [c for c in commands if c[0] > commands[0][0] + (TIMEOUT_MS + 50) * 1_000_000] if commands else []
    bad = _bad_datagrams()
    dests = {"elbow": ("127.0.0.1", rig.ports[0]), "hmd": ("127.0.0.1", rig.ports[1])}
    commands.clear()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        k = [0]

        def send_bad(t, packet):
            k[0] += 1
            if k[0] % 10 == 0 and k[0] <= 200:
                for name, items in bad.items():
                    for _, data in items:
                        s.sendto(data, dests[name])
            collect(t, packet)

        responder.run(0.6, each_cycle=send_bad)
    with_bad = list(commands)

    code = rig.stop_clean()
    report = rig.report
    assert code == 0 and report["faults"] == [], rig.log

    # without a tracker sample the command has neither psi nor head (FLAG_PSI, FLAG_HEAD clear)
    for phase, cmds in (("before the trackers", silent), ("after they fell silent", lost),
                        ("with bad datagrams only", with_bad)):
        assert len(cmds) > 50, (phase, len(cmds))
        assert all(psi is None and head is None for _, psi, head in cmds), phase

    # while they stream, psi and the head follow the operator's within the lag window
    # from the first command with both (the two trackers' first samples arrive a few cycles apart)
    first = next(i for i, c in enumerate(streaming) if c[1] is not None and c[2] is not None)
    assert streaming[first][0] - ops.t0_ns < 500_000_000  # the first sample reached the commands
    followed = streaming[first:]
    assert len(followed) > 300
    psi_true, head_true = ops.truth(followed[-1][0] - ops.t0_ns)
    psi_err, head_err = [], []
    for t, psi, head in followed:
        assert psi is not None and head is not None, f"a command {(t - ops.t0_ns) / 1e6:.0f} ms into the stream lacks psi or the head"
        end = (t - ops.t0_ns) // GRID_NS + 1
        window = slice(max(0, end - LAG_WINDOW_NS // GRID_NS - 1), end + 1)  # the operator over the lag window
        d = np.remainder(psi - psi_true[window] + math.pi, 2 * math.pi) - math.pi
        psi_err.append(math.degrees(float(np.min(np.abs(d)))))
        cos_half = np.minimum(1.0, np.abs(head_true[window] @ head))
        head_err.append(math.degrees(2.0 * float(np.arccos(cos_half.max()))))
    assert max(psi_err) < PSI_TOLERANCE_DEG, max(psi_err)
    assert max(head_err) < HEAD_TOLERANCE_DEG, max(head_err)
    psis = np.array([c[1] for c in followed])
    assert math.degrees(np.ptp(psis)) > 35.0  # the swing of 40 deg came through, not a constant
    yaws = [math.degrees(2 * math.atan2(h[3], h[0])) for _, _, h in followed]
    assert np.ptp(yaws) > 30.0  # the scan's yaw came through

    # the report: every sample accepted, every bad datagram dropped by its reason
    trackers = report["trackers"]
    elbow, hmd = trackers["elbow"], trackers["hmd"]
    assert elbow["samples"] == ops.elbow_sent > 200
    assert hmd["samples"] == ops.hmd_sim.sent > 100
    for name, t in (("elbow", elbow), ("hmd", hmd)):
        expected = {reason: 20 for reason, _ in bad[name]}
        assert {r: n for r, n in t["dropped"].items() if n} == expected, (name, t["dropped"])
        assert t["dropped_total"] == 60 and t["recv_errors"] == 0
        assert t["losses"] == 1  # silent once, after the stream
        assert 0.3 < t["fresh_fraction"] < 0.9, t  # the stream's share of the run's cycles

    # the recording holds what was sent (/master/operator, `teleop log`): every command the link's slave end
    # received is among the recorded ones, psi and head as sent, and each head with the tracker's sample time
    from tests.node_rigs import read_records

    rows = read_records(rig.recording)["/master/operator"]
    # recorded to their units' steps (rad 2^-19, unitless 2^-20) as float32: a command's values are among them to
    # within half a step plus float32's rounding; the sample time (int64) exactly
    from teleop.controllers.telemetry_schema import recording_step

    sent = [r for r in rows if math.isfinite(r["psi_sent_rad"]) and math.isfinite(r["quat_head"][0])]
    psi_rec = np.array([r["psi_sent_rad"] for r in sent])
    head_rec = np.array([r["quat_head"] for r in sent])
    sample_rec = np.array([r["head_sample_ns"] for r in sent], dtype=np.int64)
    tol_psi = recording_step("rad") / 2 + 4 * np.finfo(np.float32).eps
    tol_head = recording_step("") / 2 + np.finfo(np.float32).eps
    for t, psi, head in followed:
        match = np.flatnonzero((np.abs(psi_rec - psi) <= tol_psi) & (np.abs(head_rec - head) <= tol_head).all(axis=1))
        assert match.size, f"the command {(t - ops.t0_ns) / 1e6:.0f} ms into the stream is not recorded"
        # where the head barely moves, rows of several samples lie within a step of it: one of them is its own,
        # the script's head at that sample time to f64 rounding (the tracker sends f64), sampled on its grid
        # before the command
        own = [int(k) for k in sample_rec[match]
               if (k - ops.t0_ns) % ops.hmd_sim.period_ns == 0 and 0 <= k - ops.t0_ns < t - ops.t0_ns
               and np.allclose(ops.motion.orientation((k - ops.t0_ns) * 1e-9), head, rtol=0.0, atol=1e-9)]
        assert own, f"the head of the command {(t - ops.t0_ns) / 1e6:.0f} ms into the stream is recorded with " \
                    f"sample times {sorted(set(sample_rec[match].tolist()))}, none of them its own"
    nothing = [r for r in rows if not math.isfinite(r["quat_head"][0])]
    assert nothing and all(r["head_sample_ns"] == 0 for r in nothing)
