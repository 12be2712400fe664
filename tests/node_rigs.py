"""Rigs for the node tests: a real `teleop master|slave` process against `teleop sim-hw` on loopback, with the
link's other end played by a responder in the test process, and a systemd notify socket the node reports to.

Everything binds to 127.0.0.1 (the responder's port, the node's link on port 0: the responder answers whoever
speaks), every process is stopped and every socket closed in close().
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from teleop.link.endpoint import LinkEndpoint
from teleop.link.packets import STATUS_ENGAGED, TYPE_COMMAND, TYPE_FEEDBACK
from teleop.link.session import LinkSession
from teleop.drivers.hardware_config import read_toml_file
from tests.hil_rigs import (ROOT, free_udp_port, hardware_table, host_realtime, restore_host, skip_if_loop_overran,
                             write_hardware_file)

WATCHDOG_USEC = 200_000  # the node pings every 100 ms


class LinkResponder:
    """The peer of a node: sends the other side's packets at 1 kHz from the test's own loop (no thread), under
    SCHED_FIFO 50 while it runs where permitted (below the node's 70, as the peer node would run: at normal
    scheduling beside three real-time processes on 2 cores this loop stalled past the loss policy's 200 ms).
    A master's peer sends feedback (no wrench, engaged); a slave's peer sends a constant command with engage,
    and the operator's head orientation head(t_ns) when `head` is set (a ScriptedHead; None: no FLAG_HEAD)."""

    def __init__(self, node_side: str, every_100_cycles=None, port: int = 0):
        self.node_side = node_side
        self.head = None
        self.every_100_cycles = every_100_cycles
        tx, rx = (TYPE_FEEDBACK, TYPE_COMMAND) if node_side == "master" else (TYPE_COMMAND, TYPE_FEEDBACK)
        self.endpoint = LinkEndpoint(("127.0.0.1", port), None, LinkSession(tx, rx))
        self.port = self.endpoint.local[1]
        self.received = 0
        self.last_payload = None

    def _send(self, t: int) -> None:
        s, z3, q = self.endpoint.session, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
        if self.node_side == "master":
            buf = s.encode_feedback(t, 0, np.zeros(6), z3, q, z3, q, STATUS_ENGAGED, np.zeros(6))
        else:
            quat_head = None if self.head is None else self.head(t)
            buf = s.encode_command(t, 0, np.array([0.1, 0.0, 0.0]), q, z3, z3, None, True, quat_head, np.zeros(6))
        self.endpoint.send_bytes(buf)

    def run(self, seconds: float, send: bool = True, until=None, each_cycle=None) -> None:
        """Answer for `seconds` (sending only if `send`); stops early when until() is true; each_cycle(t_ns,
        packet or None) is called every cycle after the poll (a test's own devices, its checks)."""
        rt = host_realtime()
        try:
            self._run(seconds, send, until, each_cycle)
        finally:
            restore_host(rt)

    def _run(self, seconds: float, send: bool, until, each_cycle) -> None:
        period = 1_000_000
        t = time.monotonic_ns()
        end = t + int(seconds * 1e9)
        k = 0
        while t < end and (until is None or not until()):
            k += 1
            if self.every_100_cycles is not None and k % 100 == 0:
                self.every_100_cycles()
            packet = self.endpoint.poll(t)
            if packet is not None:
                self.received += 1
                self.last_payload = packet.payload
            if each_cycle is not None:
                each_cycle(t, packet)
            if send:
                self._send(t)
            t += period
            delay = t - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay * 1e-9)

    def close(self) -> None:
        self.endpoint.close()

    def restart(self) -> None:
        """The peer process killed and started again: its socket closed, a new one on the same port with a new
        session (its sequence begins again at 1, its sender time goes on)."""
        self.endpoint.close()
        head = self.head
        self.__init__(self.node_side, self.every_100_cycles, self.port)
        self.head = head


class ScriptedHead:
    """The operator's head as the master's HMD tracker gives it: `motion` (sim_hw/head_motion.py) from t0_ns
    on, sampled and held at rate_hz (the tracker's rate); head(t_ns) -> the orientation [w, x, y, z]."""

    def __init__(self, motion, t0_ns: int, rate_hz: float = 100.0):
        self.motion, self.t0_ns, self.sample_ns = motion, t0_ns, int(1e9 / rate_hz)

    def t_s(self, t_ns: int) -> float:
        """The motion's time at t_ns, at the last tracker sample (0 before t0_ns)."""
        return max(0, (t_ns - self.t0_ns) // self.sample_ns * self.sample_ns) * 1e-9

    def __call__(self, t_ns: int) -> np.ndarray:
        return self.motion.orientation(self.t_s(t_ns))


class NotifySocket:
    """A systemd notify socket (AF_UNIX datagrams) in a test folder; messages() returns what came so far."""

    def __init__(self, path: Path):
        self.path = str(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.setblocking(False)
        self.received: list[str] = []

    def messages(self) -> list[str]:
        while True:
            try:
                self.received.append(self.sock.recv(4096).decode())
            except BlockingIOError:
                return self.received

    def wait_for(self, field: str, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if any(field in m.split("\n") for m in self.messages()):
                return True
            select.select([self.sock], [], [], 0.05)
        return False

    def close(self) -> None:
        self.sock.close()
        os.unlink(self.path)


def side_config_with_loss(tmp_path: Path, side: str, loss: dict) -> Path:
    """The shipped config of `side` with its [link_loss] keys replaced, in tmp_path."""
    text = (ROOT / "config" / f"{side}.toml").read_text()
    start = text.index("[link_loss]")
    end = text.find("\n[", start + 1)
    table = "[link_loss]\n" + "".join(f"{k} = {v!r}\n" for k, v in ({"damping_after_ms": 10.0, "stop_after_ms": 20.0,
                                                                       "fade_ms": 20.0} | loss).items())
    path = tmp_path / f"{side}.toml"
    path.write_text(text[:start] + table + (text[end:] if end >= 0 else ""))
    return path


def node_files(tmp_path: Path, side: str, responder_port: int, board_port: int, *, transport: str = "io_board",
               faults=(), loss=None, node: dict | None = None, camera_head: bool = False,
               hardware: dict | None = None) -> tuple[Path, Path]:
    """(node file, hardware file) in tmp_path: the shipped hardware of `side` (the I/O board on board_port, or
    CAN on the node's can_interface teleop_ipc) with supervision times for a shared machine, the master's HMD
    tracker on any free port (the shipped fixed one would collide between tests), the `hardware` tables given
    (e.g. elbow_tracker, hmd) in place of the shipped ones, a link from port 0 to the responder, and the node's
    table. The shipped slave's camera head only with camera_head (its bus on teleop_ipc, also beside an I/O
    board)."""
    path, doc = hardware_table(side, transport, faults, position_timeout_ms=500, jr3_timeout_ms=500)
    if camera_head:
        head = read_toml_file(path)["hardware"]["camera_head"]
        # heartbeats every 200 ms and a second of silence allowed, as for the arm's drives on this shared machine
        doc["hardware"]["camera_head"] = head | {"heartbeat_ms": 200, "host_heartbeat_timeout_ms": 1000,
                                                 "position_timeout_ms": 500}
        node = {"can_interface": "teleop_ipc", "can_channel_prefix": "node-test-"} | (node or {})
    if "hmd" in doc["hardware"]:
        doc["hardware"]["hmd"]["local_port"] = 0
    doc["hardware"].update(hardware or {})
    if transport == "io_board":
        doc["hardware"]["io_board"].update(port=board_port, watchdog_ms=500)
    else:  # drive heartbeats every 200 ms, as `teleop bench hal` sets them for a shared machine
        doc["hardware"]["host_heartbeat_timeout_ms"] = 1000
        for d in doc["hardware"]["devices"]:
            if d["role"] == "drive":
                d["heartbeat_ms"] = 200
        node = {"can_interface": "teleop_ipc", "can_channel_prefix": "node-test-"} | (node or {})
    hw_path = write_hardware_file(tmp_path, doc)
    # a loss policy that rides out this machine's stalls unless a test sets its own
    loss = loss or {"damping_after_ms": 100.0, "stop_after_ms": 200.0, "fade_ms": 100.0}
    robot = side_config_with_loss(tmp_path, side, loss)
    (tmp_path / "link.toml").write_text(
        f'[{side}]\nbind = "127.0.0.1:0"\npeer = "127.0.0.1:{responder_port}"\n'
        f'[{"slave" if side == "master" else "master"}]\nbind = "127.0.0.1:0"\npeer = "127.0.0.1:1"\n')
    table = {"side": side, "hardware": hw_path.name, "link": "link.toml", "robot_config": robot.name,
             "overrun_fault_cycles": 1000,
             "stop_hold_ms": 200.0, "encoder_jump_slack_ms": 100.0,
             "startup_timeout_ms": 30000.0} | (node or {})
    lines = ["[node]"] + [f"{k} = {json.dumps(v)}" for k, v in table.items()]
    lines += ["[node.realtime]", "fifo_priority = 70", "lock_on_fault = true",
              "[node.recording]", 'folder = "."', f'file = "{side}.mcap"', "black_box_cycles = 500",
              "ring_cycles = 16384"]  # 16 s: the recorder process catches up at the stop on this loaded machine
    path = tmp_path / f"node_{side}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path, hw_path


class NodeRig:
    """`teleop sim-hw SIDE` and `teleop SIDE --config` as processes, a LinkResponder and a NotifySocket."""

    def __init__(self, tmp_path: Path, side: str, *, transport: str = "io_board", faults=(), loss=None,
                 node: dict | None = None, sim_extra=(), node_args=(), camera_head: bool = False,
                 hardware: dict | None = None):
        from teleop.rt.sim_hw_child import SimHwChild

        self.side, self.tmp = side, tmp_path
        self.notify = NotifySocket(tmp_path / "notify.sock")
        # the notify socket's queue holds 10 datagrams (net.unix.max_dgram_qlen): drained while answering
        self.responder = LinkResponder(side, self.notify.messages)
        self.node_path, _ = node_files(tmp_path, side, self.responder.port, free_udp_port(), transport=transport,
                                       faults=faults, loss=loss, node=node, camera_head=camera_head,
                                       hardware=hardware)
        # the node first: it waits for its devices (node.startup_timeout_ms), so the simulator's clock, which
        # times its injected faults, starts with the node's hardware coming up
        # this test's CAN buses (teleop_ipc) meet no other's
        env = dict(os.environ, NOTIFY_SOCKET=self.notify.path, WATCHDOG_USEC=str(WATCHDOG_USEC),
                   TELEOP_CAN_IPC_DIR=str(tmp_path / "can"))
        self.proc = subprocess.Popen([sys.executable, "-m", "teleop.rt.cli", side, "--config", str(self.node_path),
                                      "--json", *node_args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     cwd=ROOT, env=env)
        self.sim = None
        # sim-hw is given the node file: it serves the hardware the node names, with the node's overrides
        self.sim = SimHwChild(side, self.node_path, ("--rt-priority", "60", *sim_extra), cwd=ROOT,
                              env={k: v for k, v in env.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC")})
        self.report: dict | None = None
        self.log = ""

    @property
    def recording(self) -> Path:
        return self.tmp / f"{self.side}.mcap"

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        if not self.notify.wait_for("READY=1", timeout_s):
            self.stop()
            raise AssertionError(f"the {self.side} node sent no READY=1 in {timeout_s} s; its log:\n{self.log}")

    def stop(self, sig=signal.SIGTERM, timeout_s: float = 20.0) -> int:
        """Signal the node, answer its last cycles while it stops, and collect its report and log."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            self.responder.run(timeout_s, until=lambda: self.proc.poll() is not None)
        try:
            out, self.log = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, self.log = self.proc.communicate()
        lines = [line for line in out.splitlines() if line.strip()]
        self.report = json.loads(lines[-1]) if lines else None
        return self.proc.returncode

    def stop_clean(self, sig=signal.SIGTERM) -> int:
        """stop(), skipping the test (with the node's fault line) where the node faulted because this machine
        stalled its loop past node.overrun_fault_cycles: the clean stop the test checks was then never reached."""
        code = self.stop(sig)
        if code != 0 and self.report is not None:
            skip_if_loop_overran(self.report)
        return code

    def close(self) -> None:
        try:
            if self.proc is not None and self.proc.poll() is None:
                self.stop(signal.SIGKILL, 5.0)
        finally:
            if self.sim is not None:
                self.sim.close()
            self.responder.close()
            self.notify.close()


def read_records(path: Path) -> dict[str, list[dict]]:
    """topic -> the decoded messages of a node's recording, in order (teleop/rt/log_decode.py)."""
    from teleop.rt.log_decode import decoder
    from teleop.rt.mcap_log import load_all

    contents, messages = load_all(path)
    decoders = {cid: decoder(ch) for cid, ch in contents.channels.items()}
    out: dict[str, list[dict]] = {}
    for m in messages:
        out.setdefault(contents.channels[m.channel_id].topic, []).append(decoders[m.channel_id](m.data))
    return out


def state_per_cycle(path: Path, side: str) -> np.ndarray:
    """The node state code of every recorded cycle (the state channel is recorded on change)."""
    from teleop.rt.record_reader import read_records as read_cycles

    return read_cycles(path)[1][f"/{side}/state:state"]
