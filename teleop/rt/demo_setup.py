"""The files of one real-time demo run: the shipped demo configs (config/demo/) with free loopback ports and
the run folder, written into DIR/config/ so that the run can be repeated from its folder alone.

config/demo/ names fixed ports (the I/O boards 47300/47301, the link 47310/47311); a demo takes free ones so
that two runs (or a test beside a run) never collide. The nodes' files point at the shipped hardware files
(absolute paths) with node.board_port set, at the generated link file, and record into DIR. With the elbow
tracked (`--with-elbow`), the master's hardware file is a copy in DIR/config/ with `[hardware.elbow_tracker]`
on a free port: `teleop sim-hw master` plays the tracker of a scenario with an elbow (teleop/rt/sim_hw_elbow.py).
With the vision system (`--with-vision`): the master's hardware file gains `[hardware.hmd]` on a free port (sim-hw
master plays the HMD tracker, teleop/rt/sim_hw_head.py), the slave's is a copy with the shipped camera head
(config/hardware/slave_io_board.toml's `[hardware.camera_head]`) moved to the cross-process CAN stand-in
`teleop_ipc` on a channel of this run's own (sim-hw slave serves it there, no vcan needed), and DIR/config/video.toml
is config/video.toml with test sources on free loopback ports, decoded without a window, every frame shown however
late (as `teleop bench video`), at DEMO_VIDEO_SIZE_FPS (_video_config).
"""

from __future__ import annotations

import dataclasses
import os
import socket
from dataclasses import dataclass
from pathlib import Path

import tomli_w

from teleop.drivers.hardware_config import read_toml_file
from teleop.rt.config import SHIPPED_CONFIG_DIR

DEMO_CONFIG_DIR = SHIPPED_CONFIG_DIR / "demo"
SIDES = ("master", "slave")


@dataclass(frozen=True)
class DemoFiles:
    """What one run's processes are started with (every path absolute)."""

    out: Path
    node_config: dict[str, Path]  # side -> the node file
    hardware_config: dict[str, Path]  # side -> the hardware file sim-hw serves
    board_port: dict[str, int]  # side -> the simulated I/O board's UDP port
    link_port: dict[str, int]  # side -> the node's link port
    recording: dict[str, Path]  # side -> the node's MCAP file
    truth: dict[str, Path]  # side -> sim-hw's ground truth (.npz)
    video_config: Path | None = None  # with the vision system: the video processes' config
    video_frames: Path | None = None  # with the vision system: the receiver's CSV of the frames it showed
    cpus: dict[str, tuple[int, ...]] | None = None  # side -> the CPUs of its node's loop and of its simulator
    node_priority: dict[str, int] | None = None  # side -> its node's SCHED_FIFO priority (0: none)
    simulator_priority: dict[str, int] | None = None  # side -> its simulator's (placement.simulator_priority)
    live: dict[str, tuple[str, int]] | None = None  # side -> (host, port) of its live view (demo_live.py), or None


def free_udp_ports(n: int) -> list[int]:
    """n distinct UDP ports on 127.0.0.1 that were free a moment ago (all bound at once, then released)."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def toml_text(doc: dict) -> str:
    """A config document (nested dicts, arrays of tables, scalars) as TOML text."""
    return tomli_w.dumps(doc)


ELBOW_TRACKER_TIMEOUT_MS = 200  # the simulator, at its own priority on a shared machine, stalls for tens of ms


HMD_TIMEOUT_MS = 200  # as the elbow tracker's
SHIPPED_SLAVE_HARDWARE = SHIPPED_CONFIG_DIR / "hardware" / "slave_io_board.toml"  # its [hardware.camera_head]
SHIPPED_VIDEO_CONFIG = SHIPPED_CONFIG_DIR / "video.toml"
# The demo's streams are smaller and slower than the shipped 640x480 at 30 fps: one machine runs both sides' four
# 1 kHz processes (about 1.9 of this machine's 2 cores, README) and both video processes
DEMO_VIDEO_SIZE_FPS = (320, 240, 15)
CAMERA_HEAD_SUPERVISION_MS = 500  # config/demo/hardware's position_timeout_ms (measured: 50 ms faulted a demo run)


def _copy_with_paths(src: Path) -> dict:
    doc = read_toml_file(src)
    hw = doc["hardware"]
    hw["robot_config"] = str((src.parent / hw["robot_config"]).resolve())
    return doc


def _master_hardware(src: Path, cfg_dir: Path, elbow_port: int | None, hmd_port: int | None) -> Path:
    """A copy of the master hardware file `src` in cfg_dir with the elbow tracker and/or the HMD tracker on
    loopback ports."""
    doc = _copy_with_paths(src)
    hw, added = doc["hardware"], []
    if elbow_port is not None:
        hw["elbow_tracker"] = {"tracker_host": "127.0.0.1", "local_port": elbow_port,
                               "timeout_ms": ELBOW_TRACKER_TIMEOUT_MS}
        added.append("the operator's elbow tracker")
    if hmd_port is not None:
        hw["hmd"] = {"tracker_host": "127.0.0.1", "local_host": "127.0.0.1", "local_port": hmd_port,
                     "rate_hz": 90.0, "timeout_ms": HMD_TIMEOUT_MS}
        added.append("the operator's HMD tracker")
    path = cfg_dir / "hardware_master.toml"
    path.write_text(f"# {src} with {' and '.join(added)} (simulated by sim-hw master), for this run\n" + toml_text(doc))
    return path


def _slave_hardware_with_camera_head(src: Path, cfg_dir: Path, channel: str) -> Path:
    """A copy of the slave hardware file `src` in cfg_dir with the shipped camera head on `teleop_ipc` `channel`."""
    doc = _copy_with_paths(src)
    head = dict(read_toml_file(SHIPPED_SLAVE_HARDWARE)["hardware"]["camera_head"])
    head["interface"], head["channel"] = "teleop_ipc", channel
    # supervision that rides out a busy shared machine, as config/demo's arm has (a lab's head keeps 50 / 100 ms)
    head["position_timeout_ms"] = CAMERA_HEAD_SUPERVISION_MS
    head["host_heartbeat_timeout_ms"] = CAMERA_HEAD_SUPERVISION_MS
    doc["hardware"]["camera_head"] = head
    path = cfg_dir / "hardware_slave.toml"
    path.write_text(f"# {src} with the camera head of {SHIPPED_SLAVE_HARDWARE} on the cross-process CAN stand-in "
                    "(teleop_ipc, served by sim-hw slave), for this run\n" + toml_text(doc))
    return path


def _video_config(cfg_dir: Path) -> Path:
    """config/video.toml with test sources on free loopback ports, decoded without a window."""
    from teleop.drivers.video_config import build_video_config, video_config_toml
    from teleop.rt.bench_video import loopback_config
    from teleop.rt.config import read_toml

    shipped = build_video_config(read_toml(SHIPPED_VIDEO_CONFIG), SHIPPED_VIDEO_CONFIG)
    cfg = loopback_config(shipped)  # every frame shown however late: the figures hold the machine's stalls
    w, h, fps = DEMO_VIDEO_SIZE_FPS
    cfg = dataclasses.replace(cfg, streams=tuple(dataclasses.replace(s, width=w, height=h, fps=fps) for s in cfg.streams))
    path = cfg_dir / "video.toml"
    path.write_text(f"# {SHIPPED_VIDEO_CONFIG} with test sources on loopback, for this run\n" + video_config_toml(cfg))
    return path


def _node_cpus(paths: dict[str, Path], named: dict[str, tuple]) -> dict[str, tuple[int, ...]] | None:
    """side -> the CPUs of its node and simulator (placement.paired_cpus(): the ones its file names, else one the
    other file does not name); None: the scheduler places them. ConfigError for a named CPU this process may not
    use."""
    from teleop.errors import ConfigError
    from teleop.rt.placement import paired_cpus

    allowed = sorted(os.sched_getaffinity(0))
    for side, cpus in named.items():
        bad = [c for c in cpus if c not in allowed]
        if bad:
            raise ConfigError(f"{paths[side]}: node.realtime.cpus = {list(cpus)}: CPU {bad[0]} is not one this "
                              f"machine lets the demo use; allowed: {allowed}")
    return paired_cpus(named)


# what a run writes into its folder: an earlier run's are removed first, so that whatever the folder holds after a
# run is that run's (a run ended early writes only part of it, and a report must never read the last run's
# recordings as its own); files of other names are left alone
RUN_FILES = tuple(f"{side}{suffix}" for side in SIDES for suffix in (".mcap", ".mcap.part", ".blackbox-*.mcap")) + (
    "truth_master.npz", "truth_slave.npz", "report.json", "report.txt", "position_tracking.png",
    "force_tracking.png", "torque_tracking.png", "screw_turns.png", "video_frames.csv",
    "logs/master.json", "logs/master.log", "logs/slave.json", "logs/slave.log", "logs/video_sender.log",
    "logs/video_receiver.log", "logs/soak_processes.csv", "logs/sim-hw_master.log", "logs/sim-hw_slave.log")
# the files prepare() writes into DIR/config/ (written anew by every run)
CONFIG_FILES = ("link.toml", "node_master.toml", "node_slave.toml", "hardware_master.toml", "hardware_slave.toml",
                "video.toml")
# written into a folder when a run takes it: only a folder with it (or an earlier run's node file, from before
# the marker) has its RUN_FILES and CONFIG_FILES removed or overwritten by the next run
RUN_MARKER = ".teleop-run"
_NODE_FILE_MARK = "with this run's ports and folder"


def _written_by_a_run(out: Path) -> bool:
    """Whether `out` is a run folder: it has the marker, or (a folder of a version before the marker) an earlier
    run's node file (the first line prepare() writes into it) beside a run's recording or ground truth."""
    if (out / RUN_MARKER).is_file():
        return True
    try:
        with open(out / "config" / "node_master.toml", encoding="utf-8") as f:
            node_file = f.readline().rstrip().endswith(_NODE_FILE_MARK)
    except (OSError, UnicodeDecodeError):
        return False
    return node_file and any((out / name).is_file() for name in ("master.mcap", "slave.mcap", "truth_master.npz",
                                                                 "truth_slave.npz"))


def _take_folder(out: Path) -> None:
    """Make `out` this run's: an earlier run's files removed; a folder that is not a run's and holds a file of a
    name a run writes (a project's own config/link.toml with `--out .`) is refused (ConfigError), nothing touched."""
    from teleop.errors import ConfigError

    for sub in ("config", "logs"):  # a run writes and removes files in them: never through a link to elsewhere
        if (out / sub).is_symlink():
            raise ConfigError(f"--out {out}: {sub}/ is a symbolic link (to {os.readlink(out / sub)}); a run writes "
                              f"and replaces files in {sub}/, give a folder whose {sub}/ is its own")
        if (out / sub).exists() and not (out / sub).is_dir():  # said before anything is touched or started
            raise ConfigError(f"--out {out}: {sub} is a file, not a folder; a run writes its {sub} into {sub}/, "
                              "remove or rename the file, or give another folder")
    earlier = sorted({p for pattern in RUN_FILES for p in out.glob(pattern)}
                     | {out / "config" / name for name in CONFIG_FILES if (out / "config" / name).exists()})
    if earlier and not _written_by_a_run(out):
        names = [str(p.relative_to(out)) for p in earlier]
        shown = ", ".join(names[:6]) + (f" and {len(names) - 6} more" if len(names) > 6 else "")
        raise ConfigError(f"--out {out}: holds files a run would overwrite or remove ({shown}) and is not the "
                          f"folder of an earlier run (no {RUN_MARKER}); give a new or empty folder, or one an "
                          "earlier run wrote")
    for path in earlier:  # config/'s too: a file of the last run's options (video.toml) must not look like this one's
        if path.is_file():
            path.unlink()
    (out / RUN_MARKER).write_text("a folder of teleop demo / bench soak runs: the next run into it replaces the "
                                  "files of the last\n", encoding="utf-8")


def prepare(out: Path, source: Path = DEMO_CONFIG_DIR, with_elbow: bool = False,
            with_vision: bool = False, live: dict[str, tuple[str, int]] | None = None) -> DemoFiles:
    """Write DIR/config/{link,node_master,node_slave}.toml (with_elbow or with_vision: hardware_master.toml;
    with_vision: hardware_slave.toml and video.toml) for a run into `out` (see the module docstring). Each node's
    loop goes on the CPU that placement.paired_cpus() gives its side, unless its source file names CPUs itself."""
    from teleop.rt.node_config import NodeRealtime
    from teleop.rt.placement import simulator_priority

    from teleop.rt.output_paths import output_folder

    out = output_folder(out).resolve()
    _take_folder(out)
    cfg_dir = output_folder(out / "config")
    board_m, board_s, link_m, link_s, elbow_port, hmd_port = free_udp_ports(6)
    board, link_port = {"master": board_m, "slave": board_s}, {"master": link_m, "slave": link_s}

    link = read_toml_file(source / "link.toml")
    for side, peer in (("master", "slave"), ("slave", "master")):
        link[side]["bind"] = f"127.0.0.1:{link_port[side]}"
        link[side]["peer"] = f"127.0.0.1:{link_port[peer]}"
    link_path = cfg_dir / "link.toml"
    link_path.write_text(f"# {source / 'link.toml'} with free loopback ports, for this run\n" + toml_text(link))

    node_paths, hw_paths, recordings = {}, {}, {}
    docs = {side: read_toml_file(source / f"node_{side}.toml") for side in SIDES}
    cpus = _node_cpus({side: source / f"node_{side}.toml" for side in SIDES},
                      {side: docs[side]["node"].get("realtime", {}).get("cpus") or () for side in SIDES})
    priority = {}
    for side in SIDES:
        src = source / f"node_{side}.toml"
        doc = docs[side]
        node = doc["node"]
        realtime = node.setdefault("realtime", {})
        if cpus is not None:
            realtime["cpus"] = list(cpus[side])
        priority[side] = int(realtime.get("fifo_priority", NodeRealtime().fifo_priority))
        hw_paths[side] = (src.parent / node["hardware"]).resolve()
        if side == "master" and (with_elbow or with_vision):
            hw_paths[side] = _master_hardware(hw_paths[side], cfg_dir, elbow_port if with_elbow else None,
                                              hmd_port if with_vision else None)
        if side == "slave" and with_vision:  # a channel of this run's own: two runs never share the head's bus
            hw_paths[side] = _slave_hardware_with_camera_head(hw_paths[side], cfg_dir, f"demo-{board_s}-camera_head")
        node["hardware"] = str(hw_paths[side])
        node["link"] = str(link_path)
        if "robot_config" in node:
            node["robot_config"] = str((src.parent / node["robot_config"]).resolve())
        node["board_port"] = board[side]
        node.pop("duration_s", None)  # the demo stops both nodes itself, at the same time
        recording = node.setdefault("recording", {})
        recording["folder"] = str(out)
        recording["file"] = f"{side}.mcap"
        if live is not None:  # its recorder serves the channels to the Foxglove app (demo_live.py)
            host, port = live[side]
            recording["live"] = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
        recordings[side] = out / f"{side}.mcap"
        node_paths[side] = cfg_dir / f"node_{side}.toml"
        node_paths[side].write_text(f"# {src} {_NODE_FILE_MARK}\n" + toml_text(doc))
    return DemoFiles(out=out, node_config=node_paths, hardware_config=hw_paths, board_port=board,
                     link_port=link_port, recording=recordings,
                     truth={side: out / f"truth_{side}.npz" for side in SIDES},
                     video_config=_video_config(cfg_dir) if with_vision else None,
                     video_frames=out / "video_frames.csv" if with_vision else None,
                     cpus=cpus, node_priority=priority, live=live,
                     simulator_priority={side: simulator_priority(p, cpus is not None) for side, p in priority.items()})
