"""A node's config file: one `[node]` table naming the side's hardware file, the link file and the robot config,
with the node's own settings (real-time set-up, recording, engagement, how long to run, the overrun bound).

Paths are relative to the node file. Loading resolves everything a node needs once, at start-up
(`load_node_setup`): the validated side config, the hardware config (with the optional CAN or I/O board
overrides that put a lab's hardware file on the simulated devices), this side's link, the RealtimeSettings and
the recording's file. A bad file is a ConfigError naming the file, the key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from teleop.errors import ConfigError
from teleop.schema import build, field_bounds_text, spec

ENGAGE_POLICIES = ("auto", "never")
DURATION_MAX_S = 1e7  # node.duration_s and --duration: 116 days, a cycle count the loop holds


@dataclass(frozen=True, kw_only=True)
class NodeRealtime:
    """`[node.realtime]`: the real-time set-up of the loop's process (teleop.rt.realtime.RealtimeSettings)."""

    fifo_priority: int = spec(80, ge=0, le=99, doc="SCHED_FIFO priority 1-99 (0: leave the scheduler as it is)")
    cpus: tuple[int, ...] = spec((), ge=0, doc="CPU affinity of the loop (empty: leave it as it is)")
    lock_memory: bool = spec(True, doc="mlockall: no page fault in the loop")
    lock_on_fault: bool = spec(False, doc="with lock_memory: lock pages when first touched (smaller RSS)")
    freeze_gc: bool = spec(True, doc="gc.freeze() and no automatic collection once start-up is done")
    cpu_dma_latency_us: int | None = spec(None, ge=0, le=1_000_000,
                                          doc="hold /dev/cpu_dma_latency at this [us] (0: no deep C-states)")

    def __post_init__(self):
        if len(set(self.cpus)) != len(self.cpus):
            # the key within [node.realtime]: build() puts the table's prefix before it
            raise ValueError(f"cpus = {list(self.cpus)}: allowed distinct CPU numbers")

    def settings(self, require: bool):
        from teleop.rt.realtime import RealtimeSettings

        return RealtimeSettings(fifo_priority=self.fifo_priority or None, lock_memory=self.lock_memory,
                                lock_on_fault=self.lock_on_fault, cpus=self.cpus, freeze_gc=self.freeze_gc,
                                require=require, cpu_dma_latency_us=self.cpu_dma_latency_us)


RECORDING_PLACEHOLDERS = ("side", "utc")
NAME_MAX = 255  # bytes of one file name (Linux's file systems)
UTC_FORMAT = "%Y%m%dT%H%M%SZ"  # {utc}: the start time


def _placeholders_only(text: str, names: tuple[str, ...]) -> bool:
    """Whether every replacement field of the format string `text` is one of `names`, bare: str.format would
    also follow attributes and indexes ({utc.__class__}) and pad to any width ({side:>300})."""
    import string

    try:
        fields = list(string.Formatter().parse(text))
    except ValueError:  # an unmatched brace
        return False
    return all(name is None or (name in names and not format_spec and conversion is None)
               for _, name, format_spec, conversion in fields)


@dataclass(frozen=True, kw_only=True)
class NodeRecording:
    """`[node.recording]`: the MCAP file the recorder process writes every cycle to, and its black boxes."""

    folder: str = spec("runs", doc="folder of the recording, relative to the node file (created if missing)")
    file: str = spec("{side}-{utc}.mcap", doc="file name; {side} and {utc} (start time, UTC) are filled in")
    black_box_cycles: int = spec(2000, ge=1, le=600_000, doc="cycles written to the black box at a fault")
    ring_cycles: int = spec(4096, ge=512, le=1 << 20,
                            doc="records the hand-off ring holds (4 s at 1 kHz; at least 0.5 s: the recorder reads "
                                "it every 0.1 s, then takes what it holds into its own backlog)")
    live: str | None = spec(None, doc="HOST:PORT of a Foxglove live view (WebSocket); none: off")
    fifo_priority: int = spec(1, ge=0, le=99,
                              doc="SCHED_FIFO priority of the recorder process while the node runs real-time (0: "
                                  "normal scheduling). Keep it below the loop's: 1 keeps a starved recorder out of "
                                  "the fair class, whose deadline server (Linux 6.12+) runs it 50 ms straight above "
                                  "every real-time task, the loop included")

    def __post_init__(self):
        # the messages name the key within [node.recording]: build() puts the table's prefix before them
        if not self.file.endswith(".mcap") or "/" in self.file:
            raise ValueError(f"file = {self.file!r}: allowed a file name ending in .mcap, no folder")
        if not _placeholders_only(self.file, RECORDING_PLACEHOLDERS):
            raise ValueError(f"file = {self.file!r}: allowed placeholders {{side}} and {{utc}} only, as they are "
                             "(no attribute, index, conversion or format spec)")
        longest = len(self.file.format(side="master", utc=time.strftime(UTC_FORMAT, time.gmtime(0))).encode())
        if longest > NAME_MAX:
            raise ValueError(f"file = {self.file[:40]!r}...: {longest} bytes once filled in; allowed at most "
                             f"{NAME_MAX} (a file name's limit)")
        if self.live is not None:
            from teleop.rt.recorder import parse_live

            parse_live(self.live)


@dataclass(frozen=True, kw_only=True)
class NodeConfig:
    """The `[node]` table."""

    side: Literal["master", "slave"] = spec(doc="which node: master (ViSHaRD10) or slave (7-DoF arm)")
    hardware: str = spec(doc="the side's hardware file (config/hardware/*.toml), relative to this file")
    link: str = spec(doc="the link file (addresses, key), relative to this file; the loss policy is the side config's [link_loss]")
    robot_config: str | None = spec(None, doc="the side's robot config; default: the hardware file's robot_config")
    engage: Literal[ENGAGE_POLICIES] = spec("auto", doc="master only: 'auto' engages once READY with a fresh "
                                                        "link, 'never' stays READY (the slave follows the master)")
    duration_s: float | None = spec(None, gt=0, le=DURATION_MAX_S,
                                    doc="run this long, then stop safely; none: until SIGTERM")
    overrun_fault_cycles: int = spec(5, ge=1, le=100_000, doc="this many deadlines missed in a row is a fault")
    stop_hold_ms: float = spec(100.0, ge=0, le=10_000, doc="at a stop, hold the safe state this long before "
                                                           "the amplifiers are switched off [ms]")
    startup_timeout_ms: float = spec(3000.0, gt=0, le=600_000, doc="every joint must report a position within "
                                                                   "this after start [ms]")
    encoder_jump_slack_ms: float = spec(10.0, ge=0, le=1000, doc="the devices' timing jitter allowed in the "
                                                                 "encoder jump check [ms]")
    can_interface: str | None = spec(None, doc="put every CAN bus of the hardware file (the camera head's too) on "
                                               "this python-can interface (teleop_ipc for the simulated devices); "
                                               "none: the file's")
    can_channel_prefix: str | None = spec(None, doc="with can_interface: channel = prefix + bus name")
    board_port: int | None = spec(None, ge=1, le=65535, doc="the I/O board's UDP port instead of the hardware file's")
    realtime: NodeRealtime = field(default_factory=NodeRealtime)
    recording: NodeRecording = field(default_factory=NodeRecording)

    def __post_init__(self):
        if self.can_channel_prefix is not None and self.can_interface is None:
            raise ValueError(f"can_channel_prefix = {self.can_channel_prefix!r}: only with can_interface")
        loop, recorder = self.realtime.fifo_priority, self.recording.fifo_priority
        if loop and recorder >= loop:
            raise ValueError(f"recording.fifo_priority = {recorder}: allowed 0 to {loop - 1}, below the loop's "
                             f"realtime.fifo_priority = {loop} (a recorder must never delay the loop)")


@dataclass(frozen=True)
class NodeSetup:
    """Everything a node needs, resolved from its file: no file is read after this."""

    path: Path
    node: NodeConfig
    side_config: object  # MasterConfig or SlaveConfig
    hardware: object  # HardwareConfig
    hardware_path: Path
    link: object  # teleop.link.config.ResolvedSide
    link_path: Path
    realtime: object  # RealtimeSettings
    recording_path: Path
    duration_s: float | None
    live: str | None
    live_source: str = ""  # what gave `live`, for messages: "--live '...'" or "<file>: node.recording.live = '...'"

    @property
    def period_ns(self) -> int:
        return self.side_config.loop.period_ns


def _relative(value: str, base: Path) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() else Path(os.path.normpath(base / p))


def read_node_config(path: Path | str, doc: dict | None = None) -> NodeConfig:
    """The validated `[node]` table of `path`."""
    from teleop.drivers.hardware_config import read_toml_file

    path = Path(path)
    doc = read_toml_file(path) if doc is None else doc
    unknown = sorted(set(doc) - {"node"})
    if unknown:
        raise ConfigError(f"{path}: unknown table [{unknown[0]}]; a node file holds one [node] table")
    table = doc.get("node")
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: missing table [node] (keys: `teleop config describe node`)")
    if table.get("side") == "slave" and "engage" in table:
        raise ConfigError(f"{path}: node.engage = {table['engage']!r}: allowed only for the master (the slave "
                          "engages when the master's command says so)")
    return build(NodeConfig, table, str(path), "node")


def hardware_path(node: NodeConfig, path: Path | str) -> Path:
    """The hardware file a node file names (for `teleop sim-hw SIDE --config NODE_FILE`)."""
    return _relative(node.hardware, Path(path).parent)


def _check_hardware_side(doc: dict, hw_path: Path, node: NodeConfig) -> None:
    """The hardware file's side before the rest of it: the file is validated with its side's robot config, so
    the other side's file would be refused for a key of that config, not for its side."""
    table = doc.get("hardware")
    side = table.get("side") if isinstance(table, dict) else None
    if side in ("master", "slave") and side != node.side:
        raise ConfigError(f"{hw_path}: hardware.side = {side!r} does not match node.side = {node.side!r}; allowed: "
                          f"a {node.side} hardware file")


def _hardware(node: NodeConfig, path: Path):
    from teleop.drivers.hardware_config import load_hardware_config, read_toml_file, with_can_buses

    hw_path = hardware_path(node, path)
    try:
        doc = read_toml_file(hw_path)
        _check_hardware_side(doc, hw_path, node)
        hw = load_hardware_config(hw_path, doc)
    except ConfigError as exc:
        raise ConfigError(f"{path}: node.hardware = {node.hardware!r}: {exc}") from None
    if node.can_interface is not None:
        if hw.transport != "can" and hw.camera_head is None:
            raise ConfigError(f"{path}: node.can_interface = {node.can_interface!r}: the hardware file's transport "
                              f"is {hw.transport!r} and it has no camera head; allowed only with CAN buses "
                              "(transport 'can' or a [hardware.camera_head])")
        hw = with_can_buses(hw, node.can_interface, node.can_channel_prefix or "")
    if node.board_port is not None:
        if hw.transport != "io_board":
            raise ConfigError(f"{path}: node.board_port = {node.board_port}: the hardware file's transport is "
                              f"{hw.transport!r}, allowed only with 'io_board'")
        hw = dataclasses.replace(hw, io_board=dataclasses.replace(hw.io_board, port=node.board_port))
    return hw, hw_path


def _side_config(node: NodeConfig, path: Path, hw, hw_path: Path):
    from teleop.drivers.hardware_config import robot_config_path
    from teleop.rt.config import load_master_config, load_slave_config

    robot_path = (_relative(node.robot_config, path.parent) if node.robot_config is not None
                  else robot_config_path(hw_path, hw))
    try:
        cfg = (load_master_config if node.side == "master" else load_slave_config)(robot_path)
    except ConfigError as exc:
        key = "node.robot_config" if node.robot_config is not None else f"node.hardware's robot_config"
        raise ConfigError(f"{path}: {key} = {str(robot_path)!r}: {exc}") from None
    names, hw_names = [j.name for j in cfg.robot.joints], [j.name for j in hw.joints]
    if names != hw_names:
        raise ConfigError(f"{path}: node.robot_config = {node.robot_config!r} has joints {names}, the hardware "
                          f"file {hw_path} was built for {hw_names}; allowed: the same robot")
    if cfg.loop.period_ns != hw.period_ns:
        raise ConfigError(f"{path}: the robot config's loop.period_ns = {cfg.loop.period_ns} and the hardware "
                          f"file's hardware.period_ns = {hw.period_ns} differ; allowed: the same period")
    return cfg


def _check_duration(duration_s: float | None) -> None:
    """--duration within node.duration_s's bounds: inf or 1e308 would overflow the loop's cycle count."""
    if duration_s is not None and not (math.isfinite(duration_s) and 0 < duration_s <= DURATION_MAX_S):
        raise ConfigError(f"--duration = {duration_s!r}: allowed a finite number "
                          f"{field_bounds_text(NodeConfig, 'duration_s')}")


def _live_source(live: str | None, node: NodeConfig, path: Path) -> str:
    if live is not None:
        return f"--live {live!r}"
    return "" if node.recording.live is None else f"{path}: node.recording.live = {node.recording.live!r}"


def load_node_setup(path: Path | str, *, duration_s: float | None = None, live: str | None = None,
                    require_rt: bool = False, recording: Path | None = None, now: float | None = None) -> NodeSetup:
    """Load and check a node file and everything it names. The keyword arguments are the command line's
    overrides (--duration, --live, --require-rt, --record)."""
    from teleop.link.config import resolve_side
    from teleop.rt.config import load_link_config

    path = Path(path)
    _check_duration(duration_s)
    node = read_node_config(path)
    hw, hw_path = _hardware(node, path)
    side_cfg = _side_config(node, path, hw, hw_path)
    link_path = _relative(node.link, path.parent)
    try:
        link = resolve_side(load_link_config(link_path), node.side, link_path)
    except ConfigError as exc:
        raise ConfigError(f"{path}: node.link = {node.link!r}: {exc}") from None
    if live is not None:
        from teleop.rt.recorder import parse_live

        try:
            parse_live(live)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    if recording is None:
        utc = time.strftime(UTC_FORMAT, time.gmtime(now))
        recording = _relative(node.recording.folder, path.parent) / node.recording.file.format(side=node.side, utc=utc)
    elif Path(recording).suffix != ".mcap":
        raise ConfigError(f"--record {str(recording)!r}: allowed a file name ending in .mcap")
    return NodeSetup(path=path, node=node, side_config=side_cfg, hardware=hw, hardware_path=hw_path, link=link,
                     link_path=link_path, realtime=node.realtime.settings(require_rt), recording_path=Path(recording),
                     duration_s=duration_s if duration_s is not None else node.duration_s,
                     live=live if live is not None else node.recording.live,
                     live_source=_live_source(live, node, path))
