"""`teleop config check|describe|frames`: validate a config file, list every key with its type and range, or
find a URDF's candidate shoulder, elbow, wrist, sensor and tool frames."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from teleop.controllers.master_params import MasterConfig
from teleop.controllers.slave_params import SlaveConfig
from teleop.errors import ConfigError
from teleop.rt.config import load_master_config, load_slave_config
from teleop.schema import describe

SIDES = {
    "master": (MasterConfig, load_master_config),
    "slave": (SlaveConfig, load_slave_config),
}
EXIT_CHECK_FAILED = 1


def register(sub) -> None:
    p = sub.add_parser("config", help="check a config file, describe the keys of a side, or find a URDF's frames")
    verbs = p.add_subparsers(dest="verb", required=True)
    check = verbs.add_parser("check", help="load and validate a config (and its URDF); exit 2 if invalid")
    check.add_argument("side", choices=sorted(SIDES) + ["link", "node"], help="which schema the file follows")
    check.add_argument("path", type=Path, help="the TOML config file")
    check.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    check.add_argument("--strict", action="store_true", help="exit 1 when the check has warnings (default: warnings do not fail)")
    desc = verbs.add_parser("describe", help="every key of a config (master, slave, sim, link, hardware, node) with its type, range and default")
    desc.add_argument("side", choices=sorted(SIDES) + ["sim", "link", "hardware", "node"], help="which config to describe")
    desc.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    frames = verbs.add_parser("frames",  help="a 7-DoF URDF's frames at the home pose, the joint axes they lie on, and a "
                                   "suggested shoulder/elbow/wrist/sensor/tool frame set")
    frames.add_argument("side", choices=["slave"], help="the side the URDF is for")
    frames.add_argument("urdf", type=Path, metavar="FILE",
                        help="the URDF, or a slave config whose URDF, home pose and locked joints are used")
    frames.add_argument("--home-q-rad", type=_floats, default=None, metavar="Q1,...,Q7",
                        help="the pose to evaluate (default: the middle of every joint range)")
    frames.add_argument("--lock", action="append", default=[], metavar="JOINT=RAD", type=_lock,
                        help="hold an extra movable joint (a finger) at a position; repeatable (default: none)")
    frames.add_argument("--tolerance-m", type=float, default=1e-4,
                        help="how close to a joint axis a frame origin must be to count as on it [m] (default: 1e-4)")
    frames.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    p.set_defaults(func=run)


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.replace("[", "").replace("]", "").split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated numbers, e.g. 0,0.6,0,1.4,0,1.1,0")


def _lock(text: str):
    from teleop.controllers.robot_spec import LockedJoint

    name, sep, value = text.partition("=")
    try:
        return LockedJoint(name=name.strip(), position_rad=float(value))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected JOINT=RAD, e.g. finger_joint=0.0") from None


def run(args) -> int:
    if args.verb == "describe":
        return _describe(args)
    if args.verb == "frames":
        return _frames(args)
    if args.side == "link":
        return _check_link(args)
    if args.side == "node":
        return _check_node(args)
    _, loader = SIDES[args.side]
    warnings: list[str] = []
    cfg = loader(args.path, warnings=warnings)
    from teleop.controllers.models import master_model, slave_model

    model = (master_model if args.side == "master" else slave_model)(cfg)
    summary = {
        "side": args.side,
        "path": str(args.path),
        "urdf": cfg.robot.urdf,
        "joints": [j.name for j in cfg.robot.joints],
        "mass_kg": round(model.total_mass_kg, 3),
        "valid": True,
        "warnings": warnings,
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{args.path}: valid {args.side} config, {len(summary['joints'])} joints, "
              f"model {Path(cfg.robot.urdf).name} ({summary['mass_kg']} kg)"
              + (f", {len(warnings)} warning{'s' if len(warnings) > 1 else ''}:" if warnings else ""))
        for w in warnings:
            print(f"  warning: {w}")
    return EXIT_CHECK_FAILED if (args.strict and warnings) else 0


def _describe(args) -> int:
    if args.side == "sim":
        from teleop.sim_hw.sim_config import SimConfig

        cls = SimConfig
    elif args.side == "link":
        from teleop.link.config import LinkConfig

        cls = LinkConfig
    elif args.side == "hardware":
        from teleop.drivers.hardware_config import HardwareConfig

        cls = HardwareConfig
    elif args.side == "node":
        from teleop.rt.node_config import NodeConfig

        cls = NodeConfig
    else:
        cls = SIDES[args.side][0]
    rows = describe(cls)
    if args.side == "hardware":  # not keys of a hardware file: the loader takes the joints from robot_config
        rows = [r for r in rows if not r[0].startswith("joints")]
    if args.json:
        print(json.dumps({"side": args.side, "keys": [{"key": k, "type": t, "text": x} for k, t, x in rows]}))
        return 0
    width = max(len(k) for k, _, _ in rows) + 2
    for key, tp, text in rows:
        print(f"{key:{width}s} {tp:28s} {text}")
    return 0


def _frames_inputs_of_config(path: Path):
    """(URDF path, home_q_rad or None, locked joints) of a slave config, each key validated as the loader does."""
    from teleop.controllers.robot_model import resolve_urdf_path
    from teleop.controllers.robot_spec import LockedJoint
    from teleop.errors import ModelError
    from teleop.rt.config import read_toml
    from teleop.schema import build

    robot = read_toml(path).get("robot")
    if not isinstance(robot, dict) or not isinstance(robot.get("urdf"), str):
        raise ConfigError(f"{path}: missing key robot.urdf (the URDF to look at)")
    try:
        urdf = resolve_urdf_path(robot["urdf"], path.parent)
    except ModelError as exc:
        raise ConfigError(f"{path}: robot.urdf = {robot['urdf']!r}: {exc}") from None
    home = robot.get("home_q_rad")
    if home is not None and (not isinstance(home, list) or not all(isinstance(v, (int, float)) for v in home)):
        raise ConfigError(f"{path}: robot.home_q_rad = {home!r}: expected an array of numbers")
    locked = robot.get("locked_joints", [])
    if not isinstance(locked, list):
        raise ConfigError(f"{path}: robot.locked_joints = {locked!r}: expected an array of tables")
    locks = tuple(build(LockedJoint, item, str(path), f"robot.locked_joints[{i}]") for i, item in enumerate(locked))
    return urdf, None if home is None else tuple(float(v) for v in home), locks


def _frames(args) -> int:
    from teleop.errors import ModelError
    from teleop.rt.frame_finder import find_frames

    if not args.tolerance_m > 0:
        raise ConfigError(f"--tolerance-m = {args.tolerance_m!r}: allowed a number > 0")
    urdf, home, locks = args.urdf, args.home_q_rad, tuple(args.lock)
    if urdf.suffix == ".toml":  # a config in the making: only the keys this needs, so that its frames may be wrong
        urdf, config_home, config_locks = _frames_inputs_of_config(urdf)
        home = config_home if home is None else home
        locks = locks or config_locks
    try:
        found = find_frames(urdf, home, locks, args.tolerance_m)
    except ModelError as exc:
        raise ConfigError(str(exc)) from None
    if args.json:
        print(json.dumps(found))
        return 0
    out = sys.stdout
    print(f"{found['urdf']}: joints {', '.join(found['joints'])}; home pose {found['home_q_rad']}", file=out)
    print(f"{'frame':28s} {'type':12s} {'on body of':14s} {'position at home [m]':30s} on the axes of", file=out)
    for f in found["frames"]:
        pos = "(" + ", ".join(f"{v:+.4f}" for v in f["position_m"]) + ")"
        print(f"{f['name']:28s} {f['type']:12s} {f['body_joint']:14s} {pos:30s} {', '.join(f['on_axes_of']) or '-'}",
              file=out)
    for role, x in found["intersections"].items():
        where = "meet at " + str(x["point_m"]) if x["meet"] else "do not meet in one point"
        print(f"{role}: the axes of {', '.join(x['joints'])} {where}; frames there: "
              f"{', '.join(found['candidates'][role]) or 'none'}", file=out)
    print("suggested [robot] frames:", file=out)
    for key, name in found["suggested"].items():
        print(f"  {key} = {json.dumps(name) if name else '# none found'}", file=out)
    for note in found["notes"]:
        print(f"note: {note}", file=out)
    return 0


def _check_link(args) -> int:
    from teleop.rt.config import load_link_config

    cfg = load_link_config(args.path)
    summary = {"side": "link", "path": str(args.path), "master": vars(cfg.master), "slave": vars(cfg.slave),
               "tag": "hmac-sha256" if cfg.key_file else "crc32", "valid": True}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{args.path}: valid link config, master {cfg.master.bind} -> {cfg.master.peer}, slave "
              f"{cfg.slave.bind} -> {cfg.slave.peer}, tag {summary['tag']}")
    return 0


def _check_node(args) -> int:
    """A node file and everything it names (side config and model, hardware file, link file)."""
    from teleop.rt.node_config import load_node_setup

    setup = load_node_setup(args.path)
    hw = setup.hardware
    summary = {"side": "node", "node_side": setup.node.side, "path": str(args.path), "valid": True,
               "hardware": str(setup.hardware_path), "transport": hw.transport, "joints": hw.n_joints,
               "link": str(setup.link_path), "bind": "%s:%d" % setup.link.bind, "peer": "%s:%d" % setup.link.peer,
               "recording": str(setup.recording_path), "duration_s": setup.duration_s}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{args.path}: valid {setup.node.side} node, {hw.n_joints} joints over {hw.transport} "
              f"({setup.hardware_path}), link {summary['bind']} -> {summary['peer']}, recording {setup.recording_path}")
    return 0
