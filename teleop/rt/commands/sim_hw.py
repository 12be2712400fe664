"""`teleop sim-hw master|slave --config FILE`: a side's simulated robot on its configured buses or I/O board."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from teleop.errors import ConfigError
from teleop.rt.commands.options import add_can_bus_options
from teleop.rt.config import DEFAULT_SIM_CONFIG, DEFAULT_SLAVE_CONFIG

FAULT_HELP = ("inject a fault: KIND[,target=NAME][,at_s=S][,rate=R][,jump_counts=N], KIND one of "
              "amplifier_fault, encoder_jump, jr3_saturation, heartbeat_loss, frame_loss, bus_silence, "
              "datagram_loss, crc_corrupt (repeatable; added to hardware.faults; default: none)")


def register(sub) -> None:
    p = sub.add_parser("sim-hw", help="serve a side's simulated robot on its configured wire until SIGTERM")
    p.add_argument("side", choices=("master", "slave"), help="which robot: master (ViSHaRD10) or slave")
    p.add_argument("--config", type=Path, required=True,
                   help="the side's hardware file, e.g. config/hardware/slave_can.toml, or a node file whose "
                        "hardware (with its can_interface or board_port) is served (default: none, required)")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC", help=FAULT_HELP)
    p.add_argument("--board-port", type=int, default=None, metavar="PORT",
                   help="serve the I/O board on this UDP port instead of hardware.io_board.port (default: the file's)")
    add_can_bus_options(p, "put every CAN bus on this python-can interface (teleop_ipc, socketcan; not virtual, "
                           "whose bus no other process reaches), channel PREFIX + bus name (default: the file's "
                           "interfaces and channels)")
    p.add_argument("--without-camera-head", action="store_true",
                   help="serve the arm only, not the file's [hardware.camera_head] (default: the slave's camera head "
                        "is served on its bus when the file has one)")
    p.add_argument("--rt-priority", type=int, default=None, metavar="N",
                   help="run under SCHED_FIFO at priority N (1-99) with locked memory, where permitted "
                        "(default: normal scheduling)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise and the loss draws (default 0)")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many seconds of wall time (default: run until SIGTERM)")
    p.add_argument("--scenario", default=None, metavar="NAME",
                   help="the world of one of `teleop sim`'s scenarios (free-space, exploration, screwing, "
                        "workspace-edge): master, the operator at the handle, its clock started once every "
                        "amplifier is enabled, and with a scenario that has an elbow (elbow-swing) and a "
                        "[hardware.elbow_tracker], its tracker sending to the node; slave, the objects at the tool "
                        "(default: none, free space)")
    p.add_argument("--head-motion", default=None, metavar="NAME|FILE.csv",
                   help="with --scenario on the master and a [hardware.hmd]: play the operator's HMD tracker, the "
                        "head moving by this script (look-around, quick-turns) or recording (t_s,w,x,y,z), sending to "
                        "the node (default: none, the HMD not played)")
    p.add_argument("--sim", type=Path, default=DEFAULT_SIM_CONFIG,
                   help=f"with --scenario: the operator's arm and the objects (default: {DEFAULT_SIM_CONFIG})")
    p.add_argument("--slave-robot", type=Path, default=DEFAULT_SLAVE_CONFIG,
                   help="with --scenario on the master: the slave robot config whose [engagement] maps the "
                        f"scenario's intent into the master's frame (default: {DEFAULT_SLAVE_CONFIG})")
    p.add_argument("--truth", type=Path, default=None, metavar="FILE",
                   help="with --scenario: write the ground truth (one row per plant period: the hand's wrench "
                        "and intent, or the true tool wrench, contact and screw turns) to this .npz at the end "
                        "(default: not written)")
    p.add_argument("--json", action="store_true",
                   help="the ready line as one JSON object; the summary at the end goes to stderr as text (default: text)")
    p.set_defaults(func=run)


def parse_fault(text: str) -> dict:
    """`KIND[,key=value...]` -> a [[hardware.faults]] table (validated with the file's faults)."""
    parts = [s.strip() for s in text.split(",") if s.strip()]
    if not parts or "=" in parts[0]:
        raise ConfigError(f"--fault {text!r}: expected KIND[,key=value...], e.g. amplifier_fault,target=elbow")
    table: dict = {"kind": parts[0]}
    for item in parts[1:]:
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--fault {text!r}: {item!r} is not key=value; keys: target, at_s, rate, jump_counts")
        if key in ("at_s", "rate"):
            try:
                table[key] = float(value)
            except ValueError:
                raise ConfigError(f"--fault {text!r}: {key} = {value!r}: expected a number") from None
        elif key == "jump_counts":
            try:
                table[key] = int(value)
            except ValueError:
                raise ConfigError(f"--fault {text!r}: jump_counts = {value!r}: expected an integer") from None
        else:
            table[key] = value
    return table


EXIT_FAILED = 1  # the run served, but its ground truth could not be written
MAX_DURATION_S = 1e7  # node.duration_s's bound (teleop/rt/node_config.py): no simulator outlasts its node's limit
# python-can interfaces whose bus lives inside the one process that opens it: a node, always another process, could
# never reach a simulator on it (the lockstep and the HIL tests use `virtual` with the devices in their own process)
IN_PROCESS_CAN = ("virtual",)
CROSS_PROCESS_CAN = "teleop_ipc (the cross-process stand-in) or socketcan (vcan or a real bus)"


def _check_options(args) -> None:
    """The options that need no file, before any is read: ConfigError naming the option, its value, what is allowed."""
    d = args.duration
    if d is not None and not (math.isfinite(d) and 0 < d <= MAX_DURATION_S):
        raise ConfigError(f"--duration = {d!r}: allowed a number of seconds > 0 and <= {MAX_DURATION_S:g} "
                          "(or none: until SIGTERM)")
    if args.seed < 0:
        raise ConfigError(f"--seed = {args.seed}: allowed an integer >= 0")
    if args.rt_priority is not None and not 1 <= args.rt_priority <= 99:
        raise ConfigError(f"--rt-priority = {args.rt_priority}: allowed 1..99")
    if args.board_port is not None and not 1 <= args.board_port <= 65535:  # said of the option, not of the file
        raise ConfigError(f"--board-port = {args.board_port}: allowed >= 1 and <= 65535")
    if args.can_interface in IN_PROCESS_CAN:
        raise _in_process_error(f"--can-interface {args.can_interface}")
    if args.truth is not None:
        if args.scenario is None:
            raise ConfigError(f"--truth {args.truth}: needs --scenario (free space has no ground truth to write)")
        if args.truth.suffix != ".npz":
            raise ConfigError(f"--truth {str(args.truth)!r}: allowed a file name ending in .npz")


def _in_process_error(where: str) -> ConfigError:
    return ConfigError(f"{where}: python-can's virtual bus reaches only the process that opens it, so no node could "
                       f"talk to sim-hw on it; allowed between processes: {CROSS_PROCESS_CAN}")


def _in_process_bus(hw, args, node_key: str | None) -> str | None:
    """The key that puts a bus of `hw` on an interface of IN_PROCESS_CAN (node_key: the node file's
    can_interface, where it moved the buses), or None."""
    if node_key is not None and args.can_interface in IN_PROCESS_CAN:
        return node_key
    for i, b in enumerate(hw.buses):
        if b.interface in IN_PROCESS_CAN:
            return f"{args.config}: hardware.buses[{i}].interface = {b.interface!r}"
    head = hw.camera_head
    if head is not None and head.interface in IN_PROCESS_CAN:
        return f"{args.config}: hardware.camera_head.interface = {head.interface!r}"
    return None


def _hardware(args):
    """The hardware config to serve, with the options applied; args.config becomes the hardware file's path."""
    from teleop.drivers.hardware_config import load_hardware_config, read_toml_file

    doc = read_toml_file(args.config)
    node_can = None  # the node file's key that moved the buses
    if "node" in doc:  # a node file: serve the devices its node will talk to
        from teleop.rt.node_config import hardware_path, read_node_config

        node = read_node_config(args.config, doc)
        node_file, args.config = args.config, hardware_path(node, args.config)
        doc = read_toml_file(args.config)
        if args.board_port is None:
            args.board_port = node.board_port
        if args.can_interface is None and node.can_interface is not None:
            args.can_interface, args.can_channel_prefix = node.can_interface, node.can_channel_prefix or ""
            node_can = f"{node_file}: node.can_interface = {node.can_interface!r}"
    if args.fault and isinstance(doc.get("hardware"), dict):
        doc["hardware"].setdefault("faults", [])
        doc["hardware"]["faults"] = list(doc["hardware"]["faults"]) + [parse_fault(f) for f in args.fault]
    if args.board_port is not None and isinstance(doc.get("hardware"), dict):
        board = doc["hardware"].get("io_board")
        if not isinstance(board, dict):
            raise ConfigError(f"--board-port {args.board_port}: {args.config} has no [hardware.io_board]")
        board["port"] = args.board_port
    hw = load_hardware_config(args.config, doc)
    if args.can_interface is not None:
        if hw.transport != "can" and hw.camera_head is None:
            raise ConfigError(f"--can-interface {args.can_interface}: {args.config} has transport {hw.transport!r} "
                              "and no camera head; allowed only with CAN buses")
        from teleop.drivers.hardware_config import with_can_buses

        hw = with_can_buses(hw, args.can_interface, args.can_channel_prefix)
    if args.without_camera_head and hw.camera_head is not None:
        import dataclasses

        hw = dataclasses.replace(hw, camera_head=None)
    if hw.side != args.side:
        raise ConfigError(f"{args.config}: hardware.side = {hw.side!r}, but the command asks for {args.side!r}")
    bad_bus = _in_process_bus(hw, args, node_can)
    if bad_bus is not None:
        raise _in_process_error(bad_bus)
    return hw


def _inputs(args, given_config: Path, hw) -> dict:
    """The files this run reads, by what each is: --truth must be none of them."""
    from teleop.drivers.hardware_config import robot_config_path

    inputs = {"--config": given_config, "the hardware file": args.config,
              "the robot config": robot_config_path(args.config, hw), "--sim": args.sim}
    if args.side == "master":
        inputs["--slave-robot"] = args.slave_robot
    if args.head_motion is not None and args.head_motion.endswith(".csv"):
        inputs["--head-motion"] = Path(args.head_motion)
    return inputs


def _check_truth(args, given_config: Path, hw) -> None:
    """--truth is written at the end of the run: a path that cannot be created, or one of the run's own input files,
    is said now (output_file creates the file and removes it again, which shows what permission bits do not)."""
    from teleop.rt.output_paths import not_an_input, output_file

    not_an_input(args.truth, "--truth", _inputs(args, given_config, hw))
    output_file(args.truth, "--truth")


def _save_truth(proc, path: Path) -> bool:
    """The ground truth to `path` after the run; False, with one error line, when it cannot be written then."""
    from teleop.rt.output_paths import shown

    try:
        proc.world.truth.save(path)
    except OSError as exc:
        print(f"teleop sim-hw: error: --truth {shown(path)}: cannot write the ground truth ({exc.strerror or exc})",
              file=sys.stderr)
        return False
    return True


def run(args) -> int:
    from teleop.rt.sim_hw_runner import SimHwProcess

    _check_options(args)
    given_config = args.config
    hw = _hardware(args)
    make_world = None
    motion = None
    if args.head_motion is not None:
        if args.scenario is None or hw.side != "master" or hw.hmd is None:
            raise ConfigError(f"--head-motion {args.head_motion}: allowed only with --scenario on the master with a "
                              f"[hardware.hmd] ({args.config}: side {hw.side!r}, "
                              f"{'an' if hw.hmd is not None else 'no'} HMD)")
        from teleop.rt.sim_hw_head import head_motion

        motion = head_motion(args.head_motion)
    if args.scenario is not None:
        from teleop.rt import sim_hw_scenario as world

        scenario = world.scenario_by_name(args.scenario)
        sim = world.load_sim(args.sim)
        if hw.side == "master":
            if not args.slave_robot.exists():
                raise ConfigError(f"--slave-robot {args.slave_robot}: no such file")

            from teleop.drivers.hardware_config import robot_config_path

            master_robot = robot_config_path(args.config, hw)

            def make_world(model, q0):  # a tracked elbow when the scenario has one and the file a tracker
                return world.master_world(scenario, sim, args.slave_robot, model, q0, hw.period_ns,
                                          hw.elbow_tracker, master_robot, args.seed, hw.hmd, motion)
        else:
            def make_world(model, q0):
                return world.slave_world(scenario, sim, model, q0, hw.period_ns)
    if args.truth is not None:
        _check_truth(args, given_config, hw)
    proc = SimHwProcess(hw, args.config, seed=args.seed, make_world=make_world)
    rt_warnings = []
    if args.rt_priority is not None:
        from teleop.rt.realtime import apply_realtime

        rt_warnings = apply_realtime(priority=args.rt_priority, lock_memory=True, cpus=None).warnings

    def ready():
        if args.json:
            print(json.dumps({"ready": True, "side": hw.side, "serving": proc.describe(), "joints": hw.n_joints,
                              "scenario": args.scenario,
                              "faults": [f.kind for f in hw.faults], "rt_warnings": rt_warnings}), flush=True)
        else:
            print(f"sim-hw {hw.side} ready: {proc.describe()}, {hw.n_joints} joints + JR3"
                  + (f", scenario {args.scenario}" if args.scenario else "")
                  + (f", faults {[f.kind for f in hw.faults]}" if hw.faults else "")
                  + "".join(f"; warning: {w}" for w in rt_warnings), flush=True)

    stats = proc.run(args.duration, ready)
    saved = args.truth is not None and _save_truth(proc, args.truth)
    counters = getattr(proc.server, "counters", {})
    print(f"sim-hw {hw.side} stopped after {stats.text()}; device counters {counters}"
          + (f"; ground truth {proc.world.truth.rows} rows to {args.truth}" if saved else ""), file=sys.stderr)
    return EXIT_FAILED if args.truth is not None and not saved else 0
