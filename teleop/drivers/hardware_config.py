"""A side's hardware section: which transport, its buses and devices or the I/O board, the JR3's calibration,
and the faults the simulators inject. Loaded once by load_hardware_config, which refuses a bad file naming the
file, the key, the value and what is allowed.

A hardware file is one `[hardware]` table (config/hardware/*.toml). It names the side's robot config
(`robot_config`, relative to the hardware file), whose joints give gear ratios, torque constants and current
limits; the loaded HardwareConfig carries those joints (`joints`), so nothing past the loader reads a file.

CAN: `[[hardware.buses]]` (python-can interface and channel each) and `[[hardware.devices]]` (role "drive" per
joint, role "jr3" once), each on a bus at a node id; node ids are unique per bus across drives and JR3
bridges, and no bus may exceed MAX_BUS_LOAD worst case (bus_load.py). I/O board: `[hardware.io_board]`.
Either transport: the master's HMD tracker `[hardware.hmd]` (hmd_config.py), the slave's camera head on a CAN
bus of its own `[hardware.camera_head]` (camera_head_config.py).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from teleop.controllers.master_params import MasterConfig
from teleop.controllers.robot_spec import JointSpec
from teleop.controllers.slave_params import SlaveConfig
from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.drivers.hmd_config import HmdConfig
from teleop.drivers.elbow_tracker_config import ElbowTrackerConfig
from teleop.errors import ConfigError
from teleop.schema import build, spec
from teleop.toml_file import read_toml_file

MAX_BUS_LOAD = 0.70
"""Worst-case load a CAN bus may carry (DESIGN.md §4): the margin for EMCY bursts, SDO and retransmissions."""

FAULT_KINDS = ("amplifier_fault", "encoder_jump", "jr3_saturation", "heartbeat_loss", "frame_loss", "bus_silence",
               "datagram_loss", "crc_corrupt")
_CAN_ONLY_FAULTS = ("heartbeat_loss", "frame_loss", "bus_silence")
_BOARD_ONLY_FAULTS = ("datagram_loss", "crc_corrupt")
_RATE_FAULTS = ("frame_loss", "datagram_loss", "crc_corrupt")


@dataclass(frozen=True, kw_only=True)
class BusConfig:
    """One CAN bus of the side."""

    name: str = spec(doc="the bus's name, referenced by devices")
    interface: str = spec(doc="python-can interface (socketcan, virtual, udp_multicast, ...)")
    channel: str = spec(doc="python-can channel (vcan0, can1, a virtual channel name, a multicast group)")
    bitrate: int = spec(1_000_000, ge=10_000, le=1_000_000, doc="classic CAN bit rate [bit/s]")


@dataclass(frozen=True, kw_only=True)
class DeviceConfig:
    """One CAN device: a CiA 402 drive of one joint, or the JR3 CAN bridge."""

    role: Literal["drive", "jr3"] = spec(doc="a joint's CiA 402 drive or the JR3 CAN bridge")
    name: str = spec(doc="the device's name in messages and faults")
    bus: str = spec(doc="name of the bus it is on")
    node_id: int = spec(ge=1, le=126, doc="CANopen node id / JR3 bridge node (127 is the host's heartbeat)")
    joint: str | None = spec(None, doc="drive only: the robot joint it moves (a joint name of the robot config)")
    rated_torque_nm: float | None = spec(None, gt=0, doc="drive only: motor rated torque 0x6076 [N m], the "
                                                         "unit of the per-mille target torque")
    heartbeat_ms: int = spec(50, ge=1, le=65535, doc="drive only: heartbeat producer period 0x1017 [ms]")

    def __post_init__(self):
        if self.role == "drive":
            for key in ("joint", "rated_torque_nm"):
                if getattr(self, key) is None:
                    raise ValueError(f"{key}: missing for drive {self.name!r} (a drive needs joint and rated_torque_nm)")
        else:
            for key in ("joint", "rated_torque_nm"):
                if getattr(self, key) is not None:
                    raise ValueError(f"{key} = {getattr(self, key)!r}: not allowed for the jr3 device {self.name!r} "
                                     "(drives only)")


@dataclass(frozen=True, kw_only=True)
class IoBoardConfig:
    """The Ethernet I/O board of DESIGN.md §4: one UDP command and one state datagram per cycle."""

    host: str = spec(doc="the board's IP address")
    port: int = spec(ge=1, le=65535, doc="the board's UDP port")
    local_port: int = spec(0, ge=0, le=65535, doc="the host's UDP port (0: any free port)")
    watchdog_ms: int = spec(30, ge=1, le=65535, doc="the board disables every amplifier when no valid command "
                                                    "came for this long [ms]")
    encoder_channel: tuple[int, ...] = spec(ge=0, le=255, doc="board encoder channel of each joint, in joint order")
    amplifier_channel: tuple[int, ...] = spec(ge=0, le=255, doc="board amplifier channel of each joint")
    n_encoder_channels: int | None = spec(None, ge=1, le=256, doc="channels the board has (default: one more "
                                                                  "than the highest used)")
    n_amplifier_channels: int | None = spec(None, ge=1, le=256, doc="amplifier channels the board has (default: "
                                                                    "one more than the highest used)")

    def __post_init__(self):
        for key in ("encoder_channel", "amplifier_channel"):
            chans = getattr(self, key)
            if len(set(chans)) != len(chans):
                dup = sorted({c for c in chans if chans.count(c) > 1})
                raise ValueError(f"{key} = {list(chans)}: channel {dup[0]} used by two joints")
        for key, used in (("n_encoder_channels", self.encoder_channel), ("n_amplifier_channels", self.amplifier_channel)):
            n = getattr(self, key)
            if n is not None and used and max(used) >= n:
                raise ValueError(f"{key} = {n}: channel {max(used)} is configured, allowed >= {max(used) + 1}")

    @property
    def encoder_channels(self) -> int:
        """Encoder channels in the board's datagrams."""
        return self.n_encoder_channels if self.n_encoder_channels is not None else max(self.encoder_channel) + 1

    @property
    def amplifier_channels(self) -> int:
        """Amplifier channels in the board's datagrams."""
        return self.n_amplifier_channels if self.n_amplifier_channels is not None else max(self.amplifier_channel) + 1


def _identity6() -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(1.0 if i == j else 0.0 for j in range(6)) for i in range(6))


@dataclass(frozen=True, kw_only=True)
class Jr3Config:
    """The JR3's calibration and the tool after it."""

    calibration_matrix: tuple[tuple[float, ...], ...] = spec(
        default=_identity6(), length=6, doc="6x6 decoupling matrix, wrench = C (counts * lsb), rows fx..mz")
    tool_mass_kg: float = spec(0.0, ge=0, le=50, doc="mass of the tool after the sensor")
    tool_com_m: tuple[float, ...] = spec((0.0, 0.0, 0.0), length=3, ge=-1, le=1,
                                         doc="the tool's centre of mass in the sensor frame [m]")
    filter_cutoff_hz: float = spec(500.0, ge=0, le=655.35, doc="the sensor's low-pass cut-off (0: none) [Hz]")
    full_scale_force_n: tuple[int, ...] = spec((200, 200, 400), length=3, ge=1, le=65535,
                                               doc="the simulated JR3's force full scales fx fy fz [N] (the host reads the device's)")
    full_scale_moment_dnm: tuple[int, ...] = spec((200, 200, 200), length=3, ge=1, le=65535,
                                                  doc="the simulated JR3's moment full scales mx my mz [dN m]")


@dataclass(frozen=True, kw_only=True)
class CalibrationConfig:
    """Encoder calibration per joint; empty tuples mean offset 0, direction +1 for every joint."""

    encoder_offset_counts: tuple[int, ...] = spec((), doc="the raw reading at q = 0 of each joint [counts]")
    encoder_direction: tuple[int, ...] = spec((), ge=-1, le=1, doc="+1 or -1 per joint: the sign of counts "
                                                                   "for a positive joint angle")

    def __post_init__(self):
        if any(d == 0 for d in self.encoder_direction):
            raise ValueError(f"encoder_direction = {list(self.encoder_direction)}: allowed +1 or -1 per joint")


@dataclass(frozen=True, kw_only=True)
class FaultConfig:
    """One fault a simulator injects (`teleop sim-hw`, the virtual backend), from at_s on."""

    kind: Literal[FAULT_KINDS] = spec(doc="what goes wrong")
    at_s: float = spec(0.0, ge=0, doc="when, from the simulator's start [s]")
    target: str | None = spec(None, doc="the joint (amplifier_fault, encoder_jump), drive (heartbeat_loss) or "
                                        "bus (frame_loss, bus_silence; default all) it hits")
    rate: float | None = spec(None, gt=0, le=1, doc="frame_loss, datagram_loss, crc_corrupt: the share of "
                                                    "frames or datagrams hit")
    jump_counts: int = spec(1_000_000, doc="encoder_jump: the step of the reading [counts]")

    def __post_init__(self):
        if self.kind in _RATE_FAULTS and self.rate is None:
            raise ValueError(f"rate: missing for fault {self.kind!r} (allowed > 0 and <= 1)")
        if self.kind not in _RATE_FAULTS and self.rate is not None:
            raise ValueError(f"rate = {self.rate!r}: only for {', '.join(_RATE_FAULTS)}, not {self.kind!r}")
        if self.kind in ("amplifier_fault", "encoder_jump", "heartbeat_loss") and self.target is None:
            raise ValueError(f"target: missing for fault {self.kind!r}")


@dataclass(frozen=True, kw_only=True)
class HardwareConfig:
    """A side's hardware, validated; `joints` are the robot config's joints, in joint order."""

    side: Literal["master", "slave"] = spec(doc="which robot: master (ViSHaRD10) or slave (7-DoF arm)")
    robot_config: str = spec(doc="the side's config with its joints, relative to this file")
    transport: Literal["can", "io_board"] = spec(doc="how the host talks to the joints and the JR3")
    period_ns: int = spec(1_000_000, ge=100_000, le=100_000_000, doc="control cycle: one SYNC / datagram each [ns]")
    host_heartbeat_ms: int = spec(20, ge=1, le=65535, doc="CAN: the host's heartbeat period [ms]")
    host_heartbeat_timeout_ms: int = spec(100, ge=1, le=65535, doc="CAN: each drive's consumer time 0x1016 for "
                                                                   "the host [ms]")
    position_timeout_ms: int = spec(20, ge=2, le=10_000, doc="a joint without a new position for this long is a "
                                                             "fault of its drive or board [ms]")
    jr3_timeout_ms: int = spec(50, ge=2, le=10_000, doc="the JR3 without a new sample for this long is a fault [ms]")
    fault_reaction: Literal["power_off", "hold"] = spec(
        "power_off", doc="at a device fault: power_off removes all power at once; hold keeps the healthy joints "
                         "powered so the node's safe state can hold the arm (the faulted device's joints get no "
                         "current) until a reset or deactivate")
    buses: tuple[BusConfig, ...] = spec((), doc="CAN buses")
    devices: tuple[DeviceConfig, ...] = spec((), doc="CAN devices")
    io_board: IoBoardConfig | None = spec(None, doc="the I/O board")
    jr3: Jr3Config = spec(Jr3Config(), doc="the JR3's calibration and tool")
    calibration: CalibrationConfig = spec(CalibrationConfig(), doc="encoder calibration")
    faults: tuple[FaultConfig, ...] = spec((), doc="faults the simulators inject")
    hmd: HmdConfig | None = spec(None, doc="master only: the operator's HMD tracker")
    camera_head: CameraHeadConfig | None = spec(None, doc="slave only: the camera head on its own CAN bus")
    elbow_tracker: ElbowTrackerConfig | None = spec(None, doc="master only: the operator's arm tracker for psi")
    joints: tuple[JointSpec, ...] = spec((), doc="not a key: filled from robot_config by the loader")

    def __post_init__(self):
        if self.host_heartbeat_timeout_ms <= self.host_heartbeat_ms:
            raise ValueError(f"host_heartbeat_timeout_ms = {self.host_heartbeat_timeout_ms}: allowed > "
                             f"host_heartbeat_ms = {self.host_heartbeat_ms}")
        if self.transport == "can":
            if not self.buses:
                raise ValueError("buses: transport 'can' needs at least one [[hardware.buses]]")
            if self.io_board is not None:
                raise ValueError("io_board: not allowed with transport 'can'")
        elif self.io_board is None:
            raise ValueError("io_board: missing; transport 'io_board' needs a [hardware.io_board] table")
        elif self.buses or self.devices:
            raise ValueError("buses/devices: not allowed with transport 'io_board'")
        _check_can_topology(self)
        _check_vision(self)
        if self.elbow_tracker is not None and self.side != "master":
            raise ValueError("elbow_tracker: only the master side has an elbow tracker")
        for i, f in enumerate(self.faults):
            not_here = _CAN_ONLY_FAULTS if self.transport == "io_board" else _BOARD_ONLY_FAULTS
            on_head = (f.kind == "heartbeat_loss" and self.camera_head is not None
                       and f.target in self.camera_head.drive_names())  # the camera head is on CAN beside a board
            if f.kind in not_here and not on_head:
                raise ValueError(f"faults[{i}].kind = {f.kind!r}: not possible with transport {self.transport!r}")

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def drives(self) -> tuple[DeviceConfig, ...]:
        """The drives in joint order (after load: one per joint)."""
        order = {j.name: i for i, j in enumerate(self.joints)}
        return tuple(sorted((d for d in self.devices if d.role == "drive"), key=lambda d: order.get(d.joint, 0)))

    def jr3_device(self) -> DeviceConfig | None:
        return next((d for d in self.devices if d.role == "jr3"), None)

    def bus(self, name: str) -> BusConfig:
        return next(b for b in self.buses if b.name == name)


def with_can_buses(cfg: HardwareConfig, interface: str, channel_prefix: str = "") -> HardwareConfig:
    """The same config with every bus on python-can `interface`, channel `channel_prefix + bus name` (a
    simulation's buses: `virtual` in one process, `teleop_ipc` across processes, vcan); the camera head's bus
    too (the only CAN bus of an I/O-board side)."""
    if not interface:
        raise ConfigError(f"CAN interface {interface!r}: expected a python-can interface name")
    buses = tuple(dataclasses.replace(b, interface=interface, channel=f"{channel_prefix}{b.name}") for b in cfg.buses)
    head = cfg.camera_head  # the camera head's own bus goes with them, channel prefix + "camera_head"
    if head is not None:
        head = dataclasses.replace(head, interface=interface, channel=f"{channel_prefix}camera_head")
    return dataclasses.replace(cfg, buses=buses, camera_head=head)


def _check_can_topology(cfg: HardwareConfig) -> None:
    names = [b.name for b in cfg.buses]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ValueError(f"buses[{i}].name = {name!r}: two buses of that name")
    channels = [(b.interface, b.channel) for b in cfg.buses]
    for i, ch in enumerate(channels):
        if ch in channels[:i]:
            raise ValueError(f"buses[{i}].channel = {ch[1]!r}: bus {names[channels.index(ch)]!r} is on it too")
    seen: dict[tuple[str, int], str] = {}
    dev_names: set[str] = set()
    for i, d in enumerate(cfg.devices):
        if d.name in dev_names:
            raise ValueError(f"devices[{i}].name = {d.name!r}: two devices of that name")
        dev_names.add(d.name)
        if d.bus not in names:
            raise ValueError(f"devices[{i}].bus = {d.bus!r}: allowed {', '.join(map(repr, names))}")
        key = (d.bus, d.node_id)
        if key in seen:
            raise ValueError(f"devices[{i}].node_id = {d.node_id}: devices {seen[key]!r} and {d.name!r} both use "
                             f"node id {d.node_id} on bus {d.bus!r} (node ids are unique per bus)")
        seen[key] = d.name
    jr3s = [d.name for d in cfg.devices if d.role == "jr3"]
    if cfg.transport == "can" and len(jr3s) != 1:
        raise ValueError(f"devices: need exactly one device of role 'jr3', got {len(jr3s)} ({jr3s})")


def _check_vision(cfg: HardwareConfig) -> None:
    if cfg.hmd is not None and cfg.side != "master":
        raise ValueError("hmd: the HMD tracker is a device of the master side, not of side 'slave'")
    head = cfg.camera_head
    if head is None:
        return
    if cfg.side != "slave":
        raise ValueError("camera_head: the camera head is a device of the slave side, not of side 'master'")
    for b in cfg.buses:
        if (b.interface, b.channel) == (head.interface, head.channel):
            raise ValueError(f"camera_head.channel = {head.channel!r}: bus {b.name!r} is on it; the camera head "
                             "has a bus of its own")
    load = head.bus_load_worst(cfg.period_ns)
    if load > MAX_BUS_LOAD:
        raise ValueError(f"camera_head.cycle_divider = {head.cycle_divider}: its bus would carry {100 * load:.1f} % "
                         f"worst case at period_ns = {cfg.period_ns}, allowed <= {100 * MAX_BUS_LOAD:.0f} %; raise "
                         "cycle_divider")


def _check_against_joints(cfg: HardwareConfig, where: str) -> None:
    """Checks that need the robot's joints: a drive per joint, channel maps and calibrations of n entries."""
    n = cfg.n_joints
    joint_names = [j.name for j in cfg.joints]

    def fail(msg: str):
        raise ConfigError(f"{where}: hardware.{msg}")

    if cfg.transport == "can":
        driven: dict[str, str] = {}
        for i, d in enumerate(cfg.devices):
            if d.role != "drive":
                continue
            if d.joint not in joint_names:
                fail(f"devices[{i}].joint = {d.joint!r}: allowed one of {joint_names}")
            if d.joint in driven:
                fail(f"devices[{i}].joint = {d.joint!r}: drives {driven[d.joint]!r} and {d.name!r} both move it")
            driven[d.joint] = d.name
        missing = [j for j in joint_names if j not in driven]
        if missing:
            fail(f"devices: no drive for joint(s) {missing}; each of {joint_names} needs one")
    else:
        for key in ("encoder_channel", "amplifier_channel"):
            chans = getattr(cfg.io_board, key)
            if len(chans) != n:
                fail(f"io_board.{key} = {list(chans)}: expected {n} channels, one per joint ({joint_names})")
    for key in ("encoder_offset_counts", "encoder_direction"):
        values = getattr(cfg.calibration, key)
        if values and len(values) != n:
            fail(f"calibration.{key} = {list(values)}: expected {n} values, one per joint, or none")
    # the camera head's drives (sim-hw serves them too) may be a drive fault's target
    head_drives = list(cfg.camera_head.drive_names()) if cfg.camera_head is not None else []
    for i, f in enumerate(cfg.faults):
        if f.kind == "encoder_jump" and f.target not in joint_names:
            fail(f"faults[{i}].target = {f.target!r}: allowed one of the joints {joint_names}")
        if f.kind == "amplifier_fault" and f.target not in joint_names + head_drives:
            fail(f"faults[{i}].target = {f.target!r}: allowed one of the joints {joint_names}"
                 + (f" or the camera head's drives {head_drives}" if head_drives else ""))
        drives = [d.name for d in cfg.drives()] + head_drives
        if f.kind == "heartbeat_loss" and f.target not in drives:
            fail(f"faults[{i}].target = {f.target!r}: allowed one of the drives {drives}")
        if f.kind in ("frame_loss", "bus_silence") and f.target is not None and f.target not in [b.name for b in cfg.buses]:
            fail(f"faults[{i}].target = {f.target!r}: allowed one of the buses {[b.name for b in cfg.buses]}")


def build_hardware_config(table: dict, where: str, joints: tuple[JointSpec, ...]) -> HardwareConfig:
    """HardwareConfig from a `[hardware]` table (already read) and the robot's joints; ConfigError when bad.

    Also refuses a bus whose worst-case load exceeds MAX_BUS_LOAD, listing every bus's load."""
    from teleop.drivers.bus_load import check_bus_loads  # bus_load reads HardwareConfig: imported late

    if "joints" in table:
        raise ConfigError(f"{where}: unknown key hardware.joints; the joints come from robot_config")
    cfg = build(HardwareConfig, table, where, "hardware")
    cfg = dataclasses.replace(cfg, joints=tuple(joints))
    _check_against_joints(cfg, where)
    check_bus_loads(cfg, where)
    return cfg


def load_hardware_config(path: Path | str, table: dict | None = None) -> HardwareConfig:
    """The validated hardware section of `path` (a file with one `[hardware]` table), its robot config's joints
    resolved. ConfigError naming the file, key, value and what is allowed."""
    path = Path(path)
    doc = read_toml_file(path) if table is None else table
    unknown = sorted(set(doc) - {"hardware"})
    if unknown:
        raise ConfigError(f"{path}: unknown table [{unknown[0]}]; a hardware file holds one [hardware] table")
    if not isinstance(doc.get("hardware"), dict):
        raise ConfigError(f"{path}: missing table [hardware]")
    hw = doc["hardware"]
    side = hw.get("side")
    robot = hw.get("robot_config")
    if side not in ("master", "slave"):
        raise ConfigError(f"{path}: hardware.side = {side!r}: allowed 'master', 'slave'")
    if not isinstance(robot, str) or not robot:
        raise ConfigError(f"{path}: hardware.robot_config = {robot!r}: expected the path of the {side} config")
    joints = robot_joints_of(side, path.parent / robot)
    return build_hardware_config(hw, str(path), joints)


def robot_config_path(cfg_path: Path | str, cfg: HardwareConfig) -> Path:
    """Where the side's robot config of a loaded hardware file is."""
    return Path(cfg_path).parent / cfg.robot_config


def robot_joints_of(side: str, robot_path: Path) -> tuple[JointSpec, ...]:
    """The joints of a side's config file (the whole file validated)."""
    config_cls = MasterConfig if side == "master" else SlaveConfig
    return build(config_cls, read_toml_file(robot_path), str(robot_path)).robot.joints
