"""The files of one real-time demo run: the shipped demo configs (config/demo/) with free loopback ports and
the run folder, written into DIR/config/ so that the run can be repeated from its folder alone.

config/demo/ names fixed ports (the I/O boards 47300/47301, the link 47310/47311); a demo takes free ones so
that two runs (or a test beside a run) never collide. The nodes' files point at the shipped hardware files
(absolute paths) with node.board_port set, at the generated link file, and record into DIR. With the elbow
tracked (`--with-elbow`), the master's hardware file is a copy in DIR/config/ with `[hardware.elbow_tracker]`
on a free port: `teleop sim-hw master` plays the tracker of a scenario with an elbow (teleop/rt/sim_hw_elbow.py).
"""

from __future__ import annotations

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


def _hardware_with_elbow(src: Path, cfg_dir: Path, port: int) -> Path:
    """A copy of the master hardware file `src` in cfg_dir with the elbow tracker on loopback port `port`."""
    doc = read_toml_file(src)
    hw = doc["hardware"]
    hw["robot_config"] = str((src.parent / hw["robot_config"]).resolve())
    hw["elbow_tracker"] = {"tracker_host": "127.0.0.1", "local_port": port, "timeout_ms": ELBOW_TRACKER_TIMEOUT_MS}
    path = cfg_dir / "hardware_master.toml"
    path.write_text(f"# {src} with the operator's elbow tracker (simulated by sim-hw master), for this run\n"
                    + toml_text(doc))
    return path


def prepare(out: Path, source: Path = DEMO_CONFIG_DIR, with_elbow: bool = False) -> DemoFiles:
    """Write DIR/config/{link,node_master,node_slave}.toml (and with_elbow: hardware_master.toml) for a run into
    `out` (see the module docstring)."""
    out = Path(out).resolve()
    cfg_dir = out / "config"
    cfg_dir.mkdir(parents=True, exist_ok=True)
    board_m, board_s, link_m, link_s, elbow_port = free_udp_ports(5)
    board, link_port = {"master": board_m, "slave": board_s}, {"master": link_m, "slave": link_s}

    link = read_toml_file(source / "link.toml")
    for side, peer in (("master", "slave"), ("slave", "master")):
        link[side]["bind"] = f"127.0.0.1:{link_port[side]}"
        link[side]["peer"] = f"127.0.0.1:{link_port[peer]}"
    link_path = cfg_dir / "link.toml"
    link_path.write_text(f"# {source / 'link.toml'} with free loopback ports, for this run\n" + toml_text(link))

    node_paths, hw_paths, recordings = {}, {}, {}
    for side in SIDES:
        src = source / f"node_{side}.toml"
        doc = read_toml_file(src)
        node = doc["node"]
        hw_paths[side] = (src.parent / node["hardware"]).resolve()
        if with_elbow and side == "master":
            hw_paths[side] = _hardware_with_elbow(hw_paths[side], cfg_dir, elbow_port)
        node["hardware"] = str(hw_paths[side])
        node["link"] = str(link_path)
        if "robot_config" in node:
            node["robot_config"] = str((src.parent / node["robot_config"]).resolve())
        node["board_port"] = board[side]
        node.pop("duration_s", None)  # the demo stops both nodes itself, at the same time
        recording = node.setdefault("recording", {})
        recording["folder"] = str(out)
        recording["file"] = f"{side}.mcap"
        recordings[side] = out / f"{side}.mcap"
        node_paths[side] = cfg_dir / f"node_{side}.toml"
        node_paths[side].write_text(f"# {src} with this run's ports and folder\n" + toml_text(doc))
    return DemoFiles(out=out, node_config=node_paths, hardware_config=hw_paths, board_port=board,
                     link_port=link_port, recording=recordings,
                     truth={side: out / f"truth_{side}.npz" for side in SIDES})
