"""`teleop demo [SCENARIO]`: the system as a lab runs it, on this machine, in real time (`make demo`).

Four processes: `teleop sim-hw master` and `teleop sim-hw slave` (the simulated robots, with the scenario's
operator at the master's handle and its objects at the slave's tool), `teleop master` and `teleop slave` (the
real-time nodes on config/demo/, loopback link, free ports). It runs the scenario, stops everything cleanly,
and writes into DIR both recordings (master.mcap, slave.mcap), the ground truth of the simulators
(truth_*.npz), the logs, the plots and report.json / report.txt. `teleop sim` is the faster-than-real-time
path for the same scenarios. `--with-elbow` adds the operator's elbow tracker, `--with-vision` the vision system
(the HMD tracker, the camera head, the two camera streams: teleop.rt.demo_vision).

Exit codes: 0 every process stopped cleanly and records == cycles on both nodes; 1 a check failed (a process
failed or faulted, or a recording is short: the report names which); 2 a bad option. A run SIGINT (Ctrl-C),
SIGTERM or SIGHUP ended early stops everything in order, writes the report of what ran (`interrupted`), then ends
the process by that signal (a shell's status 130, 143, 129), whatever else it found.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from teleop.errors import ConfigError

EXIT_FAILED = 1
DEFAULT_HEAD_MOTION = "look-around"
STARTUP_NOTE = "the nodes' start-up (a few seconds) comes before this"


def register(sub) -> None:
    from teleop.sim_hw.scenarios import SCENARIOS

    p = sub.add_parser("demo", help="run a scenario on the real-time nodes and simulated robots (four processes)")
    p.add_argument("scenario", nargs="?", default="exploration", choices=sorted(SCENARIOS),
                   help="the scenario the simulated operator and environment play (default: exploration)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help=f"seconds of the run from the master's engaging (default: the scenario's length; "
                        f"{STARTUP_NOTE})")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="folder for the recordings, plots and report (default: runs/demo-SCENARIO/)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated sensors' noise (default 0)")
    p.add_argument("--with-elbow", action="store_true",
                   help="track the operator's elbow: sim-hw master plays an elbow tracker feeding the master node "
                        "its psi; needs a scenario with an elbow, e.g. elbow-swing (default: off, psi held)")
    p.add_argument("--with-vision", action="store_true",
                   help="the vision system: sim-hw master plays the operator's HMD tracker, the master node sends the "
                        "head orientation, the slave drives the simulated camera head, two test-source camera streams "
                        "run slave -> master over RTP/UDP (GStreamer); the report gains camera_head, video and "
                        "head_to_photon (default: off)")
    p.add_argument("--head-motion", default=None, metavar="NAME|FILE.csv",
                   help="with --with-vision: the operator's head, a script (look-around: a slow scan then quick "
                        "turns; quick-turns) or a recording (t_s,w,x,y,z), repeated (default: look-around)")
    p.add_argument("--live", default=None, metavar="HOST:PORT",
                   help="serve both nodes' channels live to the Foxglove app over WebSocket: the master's on PORT, "
                        "the slave's on PORT + 1 (0: any free ports; the addresses are printed before the run, on "
                        "stderr with --json, and are the report's `live`) (default: off)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    p.set_defaults(func=run)


def check_vision() -> None:
    """ConfigError (exit 2) naming what to install when GStreamer, its Python bindings or an element the demo's
    video needs is missing (asked of a child process: GStreamer never loads into this one)."""
    from teleop.drivers.video_config import build_video_config
    from teleop.drivers.video_pipeline import DEBIAN_PACKAGE, receiver_description, sender_description
    from teleop.errors import HardwareError
    from teleop.rt.bench_video import loopback_config
    from teleop.rt.config import read_toml
    from teleop.rt.demo_setup import SHIPPED_VIDEO_CONFIG
    from teleop.rt.video_gst import find_missing_elements, missing_elements_error

    cfg = loopback_config(build_video_config(read_toml(SHIPPED_VIDEO_CONFIG), SHIPPED_VIDEO_CONFIG))
    names = sorted(set(sender_description(cfg).elements) | set(receiver_description(cfg).elements))
    try:
        missing = find_missing_elements(names)
    except HardwareError as exc:  # GStreamer or its bindings cannot be loaded: the text says what to install
        raise ConfigError(f"--with-vision needs GStreamer: {exc}") from None
    if missing:
        raise ConfigError(f"--with-vision needs GStreamer's elements: {missing_elements_error(missing, DEBIAN_PACKAGE)}")


def _check(args):
    from teleop.sim_hw.scenarios import SCENARIOS

    scenario = SCENARIOS[args.scenario]
    duration = scenario.duration_s if args.duration is None else args.duration
    if not (math.isfinite(duration) and 0 < duration <= 24 * 3600):
        raise ConfigError(f"--duration = {args.duration!r}: allowed a number of seconds > 0 and <= 86400")
    if args.seed < 0:
        raise ConfigError(f"--seed = {args.seed}: allowed an integer >= 0")
    if getattr(args, "with_elbow", False) and scenario.elbow is None:
        with_elbow = sorted(name for name, s in SCENARIOS.items() if s.elbow is not None)
        raise ConfigError(f"--with-elbow: scenario {scenario.name!r} has no elbow script; allowed with "
                          f"{', '.join(with_elbow)}")
    if args.head_motion is not None and not args.with_vision:
        raise ConfigError(f"--head-motion {args.head_motion}: allowed only with --with-vision")
    if args.with_vision:
        from teleop.rt.sim_hw_head import head_motion

        args.head_motion = args.head_motion or DEFAULT_HEAD_MOTION
        head_motion(args.head_motion)  # a bad name or recording: exit 2 before anything starts
        check_vision()
    if args.live is not None:
        from teleop.rt.demo_live import live_addresses

        args.live = live_addresses(args.live)  # checked before anything starts
    return scenario, duration


def run(args) -> int:
    from teleop.rt.demo_report import build_report, report_text
    from teleop.rt.demo_run import run_demo
    from teleop.rt.demo_setup import prepare

    scenario, duration = _check(args)
    out = args.out or Path("runs") / f"demo-{scenario.name}"
    files = prepare(out, with_elbow=args.with_elbow, with_vision=args.with_vision, live=args.live)
    if files.live is not None:
        from teleop.rt.demo_live import live_urls

        urls = live_urls(files.live)
        print("teleop demo: live view (Foxglove, open connection): "
              + ", ".join(f"{side} {url}" for side, url in urls.items()),
              file=sys.stderr if args.json else sys.stdout, flush=True)
    sim_extra = None
    if args.with_vision:
        motion = str(Path(args.head_motion).resolve()) if args.head_motion.endswith(".csv") else args.head_motion
        sim_extra = {"master": ["--head-motion", motion]}
    bar = None
    if not args.json:
        from teleop.rt.progress import ProgressBar

        print(f"teleop demo: {scenario.name} ({scenario.description}), {duration:g} s in real time; starting "
              + ("the video receiver and sender, " if args.with_vision else "")
              + "sim-hw master, sim-hw slave, the slave node and the master node", flush=True)
        bar = ProgressBar(f"demo {scenario.name}", period_s=0.1)
    total = max(1, round(duration * 10))
    tick = None if bar is None else (lambda elapsed, pids: bar.update(min(total, int(elapsed * 10)), total))
    result = None
    try:
        result = run_demo(files, scenario.name, duration, seed=args.seed, on_tick=tick, sim_extra=sim_extra,
                          keep_signal_handlers=True)  # until the report is written: a signal then only asks again
        if bar is not None:
            _quietly(bar.close)
        report = build_report(result, scenario, duration, vision=args.with_vision)
        (files.out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        text = report_text(report)
        (files.out / "report.txt").write_text(text + "\n")
        _quietly(lambda: print(json.dumps(report) if args.json else text, flush=True))
        if report["failures"] and not args.json:
            _quietly(lambda: print(f"teleop demo: failed: {'; '.join(report['failures'])}", file=sys.stderr))
    finally:
        if result is not None:
            result.restore_signals()
    from teleop.rt.signal_exit import exit_code

    # ended by a signal: after the report, the process ends by it (130, 143, 129), whatever failed
    return exit_code(EXIT_FAILED if report["failures"] else 0, result.stop_signal)


def _quietly(write) -> None:
    """A write to the terminal, which may have gone (SIGHUP, EIO): the report's files are written already."""
    try:
        write()
    except OSError:
        pass
