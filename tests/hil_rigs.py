"""Rigs for the hardware-in-the-loop tests: a side's RobotHardware wired to its simulated devices.

A rig steps lockstep (simulators in this process, a virtual clock, real loopback sockets or python-can's
virtual bus) or runs against `teleop sim-hw` as a real process on the wall clock. Every rig closes what it
opened (sockets, buses, processes) in close().
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import time
from pathlib import Path

import numpy as np
import tomli_w

from teleop.drivers.hardware_config import load_hardware_config, read_toml_file
from teleop.drivers.io_board_transport import IoBoardTransport
from teleop.drivers.robot_hardware import RobotHardware
from teleop.rt.sim_hw_runner import side_model_and_home
from teleop.sim_hw.fault_schedule import FaultSchedule
from teleop.sim_hw.io_board_sim import IoBoardSimulator
from teleop.sim_hw.plant_io import PlantRobotIO

ROOT = Path(__file__).resolve().parents[1]
HW_DIR = ROOT / "config" / "hardware"
P = 1_000_000


def hardware_table(side: str, transport: str, faults=(), **hardware) -> tuple[Path, dict]:
    """(path, document) of a shipped hardware file with faults and top-level keys replaced, without the slave's
    camera head (these rigs are the arm's; tests/node_rigs.py adds it back where a test asks for it)."""
    path = HW_DIR / f"{side}_{'can' if transport == 'can' else 'io_board'}.toml"
    doc = read_toml_file(path)
    doc["hardware"].pop("camera_head", None)
    doc["hardware"]["faults"] = [dict(f) for f in faults]
    doc["hardware"].update(hardware)
    return path, doc


@contextlib.contextmanager
def closing_rigs(build):
    """A rig factory for a fixture: make(*args, **kw) returns build(*args, **kw), and every rig it made is closed
    at exit (the later ones first; each although an earlier close raised)."""
    with contextlib.ExitStack() as stack:
        def make(*args, **kw):
            rig = build(*args, **kw)
            stack.callback(rig.close)
            return rig

        yield make


class VirtualClockRig:
    """A rig whose simulated devices (`devices`, over the plant `io`) run in this process on a virtual clock: the
    host's set-up waits step them (idle), each cycle advances them before the host reads and lets them answer the
    cycle's commands after it writes."""

    def _idle(self):
        self.devices.step(self.t_ns)

    def begin_cycle(self, t_ns: int) -> None:
        """The devices' time advances to t_ns before the host reads."""
        self.t_ns = t_ns
        self.io.step(t_ns)
        self.devices.step(t_ns)

    def end_cycle(self, t_ns: int) -> None:
        """The devices see the cycle's commands: the board replies at once; on CAN the SYNC just sent makes the
        drives answer with their TPDOs and the bridge with its frames."""
        self.devices.step(t_ns)

    def clock(self, k: int) -> int:
        return k * P

    def wait_until(self, t_ns: int) -> None:
        pass

    def close(self):
        self.hardware.shutdown()
        self.devices.close()


class LockstepBoardRig(VirtualClockRig):
    """The I/O board simulator and the plant in this process, over real loopback UDP, on a virtual clock."""

    def __init__(self, side: str, faults=(), seed: int = 0, **hardware):
        path, doc = hardware_table(side, "io_board", faults, **hardware)
        self.sim_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sim_sock.bind(("127.0.0.1", 0))
        doc["hardware"]["io_board"]["port"] = self.sim_sock.getsockname()[1]
        self.hw = load_hardware_config(path, doc)
        self.model, self.q0 = side_model_and_home(self.hw, path)
        self.io = PlantRobotIO(self.hw, self.model, self.q0, faults=FaultSchedule(self.hw.faults, seed), seed=seed)
        self.devices = IoBoardSimulator(self.hw, self.io, sock=self.sim_sock)
        self.t_ns = 0
        self.transport = IoBoardTransport(self.hw, idle=self._idle)
        self.hardware = RobotHardware(self.hw, self.transport, self.model)

    @property
    def board(self):
        return self.devices


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_hardware_file(tmp_path: Path, doc: dict) -> Path:
    """doc as a TOML file in tmp_path, its robot_config made absolute."""
    hw = doc["hardware"]
    hw["robot_config"] = str((HW_DIR / hw["robot_config"]).resolve())
    path = tmp_path / "hardware.toml"
    path.write_text(tomli_w.dumps(doc))
    return path


class WallClockRig:
    """A rig whose simulated devices run in their own process on the wall clock: the host only waits for each
    cycle's deadline (nothing to step between cycles)."""

    def _start_host(self, transport) -> None:
        """The host against the simulator process (self.hw, self.model set): RobotHardware over `transport`, the
        test's loop under SCHED_FIFO where permitted, cycle 0 now. The plant lives in the other process: no io."""
        self.io = None
        self.transport = transport
        # simulators in another process on a loaded machine can answer tens of ms late, with the plant caught up
        self.hardware = RobotHardware(self.hw, transport, self.model, jump_slack_s=0.1)
        self._rt = host_realtime()
        self._t0 = time.monotonic_ns()

    def begin_cycle(self, t_ns):
        pass

    def end_cycle(self, t_ns):
        pass

    def clock(self, k: int) -> int:
        return self._t0 + k * P

    def restart_clock(self) -> None:
        """Cycle 0 is now: after a set-up that took longer than cycles' worth of time (SDOs to a simulator on a
        loaded machine), the cycles that follow are still a period apart instead of all at once."""
        self._t0 = time.monotonic_ns()

    def wait_until(self, t_ns: int) -> None:
        delay = (t_ns - time.monotonic_ns()) * 1e-9
        if delay > 0:
            time.sleep(delay)


class ProcessBoardRig(WallClockRig):
    """RobotHardware over loopback UDP against `teleop sim-hw` (the board simulator in its own process)."""

    def __init__(self, side: str, tmp_path: Path, faults=(), extra=()):
        path, doc = hardware_table(side, "io_board", faults)
        doc["hardware"]["io_board"]["port"] = free_udp_port()
        # this machine is shared: a host or board process can stall for tens of ms, which would trip a 30 ms
        # watchdog; its behaviour is tested in lockstep
        doc["hardware"]["io_board"]["watchdog_ms"] = 500
        doc["hardware"].update(position_timeout_ms=500, jr3_timeout_ms=500)
        cfg_path = write_hardware_file(tmp_path, doc)
        self.hw = load_hardware_config(cfg_path)
        self.model, self.q0 = side_model_and_home(self.hw, cfg_path)
        # the simulated board under SCHED_FIFO (where permitted): on a loaded machine a normal process lags
        from teleop.rt.sim_hw_child import SimHwChild

        self.sim = SimHwChild(side, cfg_path, ("--rt-priority", "60", *extra), cwd=ROOT)
        self._start_host(IoBoardTransport(self.hw))

    def close(self):
        try:
            self.hardware.shutdown()
            self.sim.close()
        finally:
            restore_host(self._rt)


def host_realtime():
    """The test's host loop under SCHED_FIFO 50 where permitted (as the node's loop runs), so that this loaded
    machine does not stall it beyond the devices' watchdogs; restore_host() undoes it."""
    from teleop.rt.realtime import apply_realtime

    return apply_realtime(priority=50, lock_memory=False, cpus=None)


def restore_host(report) -> None:
    from teleop.rt.realtime import restore_normal_scheduling

    restore_normal_scheduling(report)


def hold_gains(rig, stiff: bool):
    """Joint PD(+I) gains scaled by each joint's inertia (the diagonal of M(q0), rotor inertia included):
    kp = w^2 M_ii, kd = 2 zeta w M_ii, ki = kp / T_i. w = 30 rad/s in lockstep (one cycle of latency);
    10 rad/s on the wall clock of a shared machine, where replies come a few cycles late at times."""
    import pinocchio as pin

    model = rig.model.model
    m = np.diag(pin.crba(model, model.createData(), rig.q0)).copy()
    w = 30.0 if stiff else 10.0
    return w * w * m, 2 * 0.9 * w * m, (w * w * m) / 0.3


def run_cycles(rig, n_cycles: int, target=None, start: int = 0, stop_on_error: bool = False, on_cycle=None):
    """n_cycles of read -> PD + gravity -> write; returns the readings. target None holds the first reading."""
    h = rig.hardware
    kp, kd, ki = hold_gains(rig, rig.io is not None)
    integral_nm = np.zeros(h.n)  # integral action: the joints' friction is not to hold them off target
    friction = np.array([j.coulomb_friction_nm for j in rig.hw.joints])
    readings = []
    for k in range(start, start + n_cycles):
        t = rig.clock(k)
        rig.wait_until(t)
        rig.begin_cycle(t)
        r = h.read(t, P)
        readings.append(r)
        if target is None:
            target = r.q_rad.copy()
        error = target - r.q_rad
        integral_nm = np.clip(integral_nm + ki * error * (P * 1e-9), -1.5 * friction - 0.2, 1.5 * friction + 0.2)
        tau = kp * error + integral_nm - kd * r.dq_rad_s + rig.model.gravity_torque(r.q_rad)
        if on_cycle is not None:
            on_cycle(k, r)
        h.write(t, P, tau)
        rig.end_cycle(t)
        if stop_on_error and r.state.value == "error":
            break
    return readings


def bring_up(rig, max_cycles: int = 100) -> np.ndarray:
    """configure, cycles with the amplifiers off until every joint has a reading, activate; returns the first
    angles [rad]. rig.k0 is the next cycle."""
    h = rig.hardware
    h.configure()
    getattr(rig, "restart_clock", lambda: None)()  # a wall-clock rig's cycles start after the set-up
    for k in range(max_cycles):
        t = rig.clock(k)
        rig.wait_until(t)
        rig.begin_cycle(t)
        r = h.read(t, P)
        if r.joints_fresh.all():
            h.activate()
        h.write(t, P, np.zeros(h.n))
        rig.end_cycle(t)
        if h.state.value == "active":
            rig.k0 = k + 1
            return r.q_rad
    raise AssertionError(f"no reading of every joint in {max_cycles} cycles: {h.state}, {h.error}")


# --- CAN ------------------------------------------------------------------------------------------------------
VCAN = [f"vcan{i}" for i in range(5)]


def never_began(failures: list[str]) -> str:
    """The demo's failure line saying a node faulted before the master engaged (the run never began: no figures
    to check), or ""."""
    return next((f for f in failures if " faulted before the " in f), "")


STALL_EVIDENCE_MS = 20.0  # a node's loop this late at worst was stalled by the machine (its own cycle is < 1 ms)


def skip_if_loop_overran(report: dict) -> None:
    """Skip (with the node's own fault line) where the node's first fault was this machine's: it could not run
    the loop at 1 kHz (node.overrun_fault_cycles deadlines missed in a row), or the arm stopped following its
    reference (the following-error window) in a run whose loop the machine stalled for STALL_EVIDENCE_MS or more.
    What the test checks was then never reached. Any other fault is the test's to judge."""
    import pytest

    faults = report.get("faults") or []
    if not faults:
        return
    if "deadlines missed in a row" in faults[0]:
        pytest.skip(f"this machine did not run the node's loop at its rate: {faults[0]}")
    late_ms = ((report.get("loop") or {}).get("lateness_max_us") or 0.0) / 1e3
    if "the arm does not follow" in faults[0] and late_ms >= STALL_EVIDENCE_MS:
        pytest.skip(f"this machine stalled the node's loop ({late_ms:.0f} ms late at worst) and the arm did not "
                    f"follow: {faults[0]}")


def vcan_missing() -> str:
    """'' when vcan0-vcan4 exist, else why the socketcan backend cannot run (scripts/vcan-up.sh creates them)."""
    missing = [v for v in VCAN if not Path(f"/sys/class/net/{v}").exists()]
    return f"{', '.join(missing)} do not exist (sudo scripts/vcan-up.sh creates them)" if missing else ""


def fault_options(faults) -> list[str]:
    """--fault options of sim-hw for fault tables."""
    out = []
    for f in faults:
        out += ["--fault", ",".join([f["kind"]] + [f"{k}={v}" for k, v in f.items() if k != "kind"])]
    return out


class LockstepCanRig(VirtualClockRig):
    """The drive and JR3 bridge simulators (CanDeviceSet) and the plant in this process, on python-can's
    `virtual` bus (or SocketCAN vcan), on a virtual clock."""

    _serial = 0

    def __init__(self, side: str, faults=(), seed: int = 0, interface: str = "virtual", **hardware):
        from teleop.drivers.can_transport import CanTransport
        from teleop.drivers.hardware_config import with_can_buses
        from teleop.sim_hw.can_device_set import CanDeviceSet

        LockstepCanRig._serial += 1
        path, doc = hardware_table(side, "can", faults, **hardware)
        prefix = "v" if interface == "socketcan" else f"hil{os.getpid()}-{LockstepCanRig._serial}-"
        self.hw = with_can_buses(load_hardware_config(path, doc), interface, prefix)
        self.model, self.q0 = side_model_and_home(self.hw, path)
        self.io = PlantRobotIO(self.hw, self.model, self.q0, faults=FaultSchedule(self.hw.faults, seed), seed=seed)
        self.devices = CanDeviceSet(self.hw, self.io, faults=FaultSchedule(self.hw.faults, seed))
        self.t_ns = 0
        self.transport = CanTransport(self.hw, idle=self._idle)
        self.hardware = RobotHardware(self.hw, self.transport, self.model)



class ProcessCanRig(WallClockRig):
    """RobotHardware over the cross-process CAN stand-in (teleop_ipc) against `teleop sim-hw` as a process."""

    def __init__(self, side: str, tmp_path: Path, faults=(), extra=(), interface: str = "teleop_ipc"):
        from teleop.drivers.can_transport import CanTransport
        from teleop.drivers.hardware_config import with_can_buses
        from teleop.rt.sim_hw_child import SimHwChild

        path = HW_DIR / f"{side}_can.toml"
        prefix = "v" if interface == "socketcan" else "hil-"
        self.env = dict(os.environ, TELEOP_CAN_IPC_DIR=str(tmp_path / "can"))
        self._old_dir = os.environ.get("TELEOP_CAN_IPC_DIR")
        os.environ["TELEOP_CAN_IPC_DIR"] = self.env["TELEOP_CAN_IPC_DIR"]
        # this machine is shared: either process can stall for tens of ms; the timeouts are tested in lockstep
        hw = with_can_buses(load_hardware_config(path), interface, prefix)
        # drives' heartbeats every 200 ms (set by the host over SDO 0x1017): supervised after 500 ms
        devices = tuple(dataclasses.replace(d, heartbeat_ms=200) if d.role == "drive" else d for d in hw.devices)
        self.hw = dataclasses.replace(hw, devices=devices, position_timeout_ms=500, jr3_timeout_ms=500,
                                      host_heartbeat_timeout_ms=1000)
        self.model, self.q0 = side_model_and_home(self.hw, path)
        self.sim = SimHwChild(side, path, ("--can-interface", interface, "--can-channel-prefix", prefix,
                                           "--rt-priority", "60", "--without-camera-head", *fault_options(faults),
                                           *extra),
                              cwd=ROOT, env=self.env)
        self._start_host(CanTransport(self.hw))

    def close(self):
        try:
            self.hardware.shutdown()
        finally:
            self.sim.close()
            restore_host(self._rt)
            if self._old_dir is None:
                os.environ.pop("TELEOP_CAN_IPC_DIR", None)
            else:
                os.environ["TELEOP_CAN_IPC_DIR"] = self._old_dir
