"""`teleop video send|receive --config FILE`: the slave's camera streams to the master's HMD (the processes the
systemd units teleop-video-sender/-receiver run); `teleop video check`: a config valid and its GStreamer elements
installed; `teleop video describe`: every key of config/video.toml."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from teleop.rt.commands.options import number_option
from teleop.rt.config import SHIPPED_CONFIG_DIR

DEFAULT_VIDEO_CONFIG = SHIPPED_CONFIG_DIR / "video.toml"
EPILOG = """exit codes: 0 stopped as asked (SIGTERM, SIGINT, --seconds); 1 GStreamer reported an error while running
(its text on stderr); 2 a bad config or option, or a GStreamer element or the Python bindings missing (named,
with the Debian package to install)."""


def register(sub) -> None:
    p = sub.add_parser("video", help="camera streams slave -> master over RTP/UDP (GStreamer): send, receive, check, describe")
    which = p.add_subparsers(dest="video", required=True)
    for name, role, what in (("send", "sender", "the cameras (or test sources) to the receiver, until SIGTERM"),
                             ("receive", "receiver", "the streams to the display, with latency and lost frames")):
        c = which.add_parser(name, help=what, epilog=EPILOG)
        c.add_argument("--config", type=Path, default=DEFAULT_VIDEO_CONFIG,
                       help=f"video config (default: {DEFAULT_VIDEO_CONFIG})")
        if role == "sender":
            c.add_argument("--host", default=None,
                           help="send to this host instead of the config's receiver_host (default: the config's)")
        else:
            c.add_argument("--display", choices=("none", "window", "side_by_side"), default=None,
                           help="override the config's display (default: the config's)")
            c.add_argument("--warmup", type=number_option("--warmup", 0, 60), default=0.0,
                           help="seconds of each stream's first frames left out of the latency figures, not of the "
                                "counts (0-60; default: 0)")
            c.add_argument("--frames-out", type=Path, default=None, metavar="FILE.csv",
                           help="at the end, write each frame shown (stream, capture and display CLOCK_REALTIME [ns]) "
                                "to this CSV (default: not written)")
        c.add_argument("--seconds", type=number_option("--seconds", 0, low_open=True), default=None,
                       help="stop after this long (default: run until SIGTERM or SIGINT)")
        c.add_argument("--status-interval", type=number_option("--status-interval", 0.05, 60), default=1.0,
                       help="seconds between status reports (0.05-60; default: 1)")
        out = c.add_mutually_exclusive_group()
        out.add_argument("--json", action="store_true",
                         help="print exactly one JSON object at the end: per stream counts and latency (default: human-readable)")
        out.add_argument("--events", action="store_true",
                         help="print one JSON line per event (ready, status, stopped) for a supervising process "
                              "(default: human-readable)")
        c.set_defaults(func=run, role=role)
    k = which.add_parser("check", help="load and validate a video config and look for every GStreamer element it needs",
                         epilog="exit codes: 0 valid and every element found; 1 an element or GStreamer's Python "
                                "bindings missing (named, with the Debian package); 2 a bad config")
    k.add_argument("--config", type=Path, default=DEFAULT_VIDEO_CONFIG,
                   help=f"video config (default: {DEFAULT_VIDEO_CONFIG})")
    k.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    k.set_defaults(func=run_check)
    d = which.add_parser("describe", help="every key of the video config with its type, range and default")
    d.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    d.set_defaults(func=run_describe)


def load_video_config(path: Path):
    from teleop.drivers.video_config import build_video_config
    from teleop.rt.config import read_toml

    return build_video_config(read_toml(path), path)


def _human(event: dict) -> None:
    kind, role = event["event"], event["role"]
    if kind == "ready":
        print(f"video {role}: playing {', '.join(event['streams'])} (pid {event['pid']})", flush=True)
        return
    for name, s in event["streams"].items():
        if role == "sender":
            text = f"{s['frames']} frames, {s['packets']} packets sent"
        else:
            text = (f"{s['frames']} frames at {s['fps']} fps, {s['frames_lost']} lost ({s['frames_too_old']} too old), latency p50 "
                    f"{s['latency_ms_p50']} p99 {s['latency_ms_p99']} max {s['latency_ms_max']} ms, "
                    f"{s['packets_lost']} packets lost")
        print(f"video {role} {kind} t={event['t_s']:.1f} s  {name}: {text}", flush=True)
    if kind == "stopped" and event["error"]:
        print(f"video {role}: GStreamer error: {event['error']}", file=sys.stderr, flush=True)


def run(args) -> int:
    from teleop.rt.video_process import VideoProcess

    cfg = load_video_config(args.config)
    if getattr(args, "frames_out", None) is not None:
        from teleop.rt.output_paths import output_file

        output_file(args.frames_out, "--frames-out")  # written at the end: a path that cannot be is said now
    last: dict = {}

    def on_event(event: dict) -> None:
        last.update(event)
        if args.events:
            print(json.dumps(event), flush=True)
        elif not args.json:
            _human(event)

    kwargs = ({"host": args.host} if args.role == "sender"
              else {"display": args.display, "warmup_s": args.warmup, "frames_out": args.frames_out})
    process = VideoProcess(cfg, args.role, on_event=on_event, status_interval_s=args.status_interval, **kwargs)
    code = process.run(args.seconds)
    if args.json:
        print(json.dumps({"role": args.role, "exit": code, "error": process.error, "streams": process.report()}))
    elif args.events and process.error:
        print(f"teleop video: GStreamer error: {process.error}", file=sys.stderr, flush=True)
    return code


def run_check(args) -> int:
    """The config loads (else exit 2 from the CLI); then each role's elements looked up in this GStreamer."""
    from teleop.drivers.video_pipeline import DEBIAN_PACKAGE, receiver_description, sender_description
    from teleop.errors import HardwareError
    from teleop.rt.video_gst import find_missing_elements, missing_elements_error

    cfg = load_video_config(args.config)
    result = {"config": str(args.config), "valid": True,
              "streams": {s.name: {"source": s.source, "codec": s.codec, "size": f"{s.width}x{s.height}",
                                   "fps": s.fps, "port": s.port} for s in cfg.streams},
              "missing": {}, "problem": None}
    try:  # asked of a child: GStreamer must not load into this process (teleop.rt.video_gst)
        for role, desc in (("sender", sender_description(cfg)), ("receiver", receiver_description(cfg))):
            missing = find_missing_elements(desc.elements)
            if missing:
                result["missing"][role] = missing
                result["problem"] = str(missing_elements_error(missing, DEBIAN_PACKAGE))
    except HardwareError as exc:  # no bindings or no GStreamer: the config is still valid
        result["problem"] = str(exc)
    ok = result["problem"] is None
    if args.json:
        print(json.dumps(result))
        return 0 if ok else 1
    print(f"{args.config}: valid; " + ", ".join(f"{n} {v['source']} {v['codec']} {v['size']}@{v['fps']} -> port "
                                              f"{v['port']}" for n, v in result["streams"].items()))
    print("  every GStreamer element of the sender and the receiver is installed" if ok
          else f"  {result['problem']}")
    return 0 if ok else 1


def run_describe(args) -> int:
    from teleop.drivers.video_config import VideoConfig
    from teleop.schema import describe

    rows = describe(VideoConfig)
    if args.json:
        print(json.dumps({"keys": [{"key": k, "type": t, "doc": d} for k, t, d in rows]}))
        return 0
    width = max(len(k) for k, _, _ in rows)
    for key, type_words, doc in rows:
        print(f"{key:{width}s}  {type_words}  {doc}")
    return 0
