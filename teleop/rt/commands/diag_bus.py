"""`teleop diag bus --config FILE [--seconds S] [--log FILE] [--json]`: one side's CAN traffic, decoded."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from teleop.errors import ConfigError
from teleop.rt.commands.options import add_can_bus_options

JSON_SECONDS = 2.0
"""How long --json listens when --seconds is not given [s]."""
POLL_S = 0.001
"""Sleep between two drains of the buses: frames wait at most this long in the interfaces' queues."""

HEX_KEYS = {"statusword": 4, "controlword": 4, "error_code": 4, "error_register": 2, "command": 2, "index": 4,
            "abort_code": 8, "error_class": 8}
"""Fields shown in hex in the live lines (digits each), as CiA 301/402 documents them."""

EXAMPLE = """example:
  teleop diag bus --config config/hardware/slave_can.toml              # live, one line per frame, Ctrl-C stops
  teleop diag bus --config config/hardware/slave_can.toml --seconds 5 --log run.blf --json
exit codes: 0 every configured device heard and none in fault; 1 a device not heard, in FAULT or with an
EMCY error not reset; 2 usage or config error (e.g. a hardware file with transport "io_board")."""


def register(sub) -> None:
    p = sub.add_parser("bus", help="listen to a side's CAN buses: frames decoded, devices' NMT and CiA 402 "
                                   "states, EMCY history, error counters", epilog=EXAMPLE,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", type=Path, required=True,
                   help="a CAN hardware file, e.g. config/hardware/slave_can.toml (default: none, required)")
    p.add_argument("--seconds", type=float, default=None, metavar="S",
                   help=f"listen this long [s] (default: until Ctrl-C; with --json {JSON_SECONDS:g})")
    p.add_argument("--log", type=Path, default=None, metavar="FILE",
                   help="write every frame to FILE, format by extension: .asc, .blf, .csv, .log (python-can, "
                        "SavvyCAN) (default: no capture)")
    add_can_bus_options(p, "listen on this python-can interface instead (teleop_ipc, virtual, socketcan), channel "
                           "PREFIX + bus name, as `teleop sim-hw` serves it (default: the file's interfaces)")
    p.add_argument("--json", action="store_true",
                   help="print exactly one JSON object after --seconds (default: a human-readable line per frame)")
    p.set_defaults(func=run)


def format_frame(frame) -> str:
    d = frame.decoded
    who = f" {d.device}" if d.device else ""
    fields = " ".join(f"{k}=0x{v:0{HEX_KEYS[k]}x}" if k in HEX_KEYS and isinstance(v, int) else f"{k}={v}"
                      for k, v in d.fields.items())
    return (f"{frame.timestamp_s:17.6f}  {frame.bus:8s} {frame.can_id:03X} [{len(frame.data)}] "
            f"{frame.data.hex(' ').upper():23s}  {d.name}{who}  {fields}")


def run(args) -> int:
    from teleop.drivers.hardware_config import load_hardware_config, with_can_buses
    from teleop.rt.bus_monitor import BusMonitor

    seconds = args.seconds if args.seconds is not None else (JSON_SECONDS if args.json else None)
    if seconds is not None and not seconds > 0:
        raise ConfigError(f"--seconds = {args.seconds!r}: allowed a number > 0 (or none: until Ctrl-C)")
    if args.can_channel_prefix and args.can_interface is None:
        raise ConfigError(f"--can-channel-prefix {args.can_channel_prefix!r}: only with --can-interface")
    hw = load_hardware_config(args.config)
    if hw.transport != "can":
        raise ConfigError(f"{args.config}: transport {hw.transport!r}; `diag bus` needs transport 'can' "
                          "(a config/hardware/*_can.toml file)")
    if args.can_interface is not None:
        hw = with_can_buses(hw, args.can_interface, args.can_channel_prefix)
    if args.log is not None:
        from teleop.rt.output_paths import output_file

        output_file(args.log, "--log")
    monitor = BusMonitor(hw, args.log)
    try:
        if not args.json:
            print(f"listening to {', '.join(f'{b.name} ({b.interface} {b.channel})' for b in hw.buses)}"
                  + (f" for {seconds:g} s" if seconds else ", Ctrl-C stops"), flush=True)
        deadline = time.monotonic() + seconds if seconds is not None else None
        try:
            while deadline is None or time.monotonic() < deadline:
                for frame in monitor.drain():
                    if not args.json:
                        print(format_frame(frame))
                time.sleep(POLL_S)
            monitor.drain()
        except KeyboardInterrupt:
            pass
        summary = monitor.summary()
    finally:
        monitor.close()
    summary = {"config": str(args.config), "seconds": seconds} | summary
    if args.json:
        print(json.dumps(summary))
    else:
        print_summary(summary)
    return 1 if summary["problems"] else 0


def print_summary(s: dict) -> None:
    print("devices:")
    for d in s["devices"]:
        state = (f"NMT {d['nmt_state'] or '-'}, CiA 402 {d['cia402_state'] or '-'}" if d["heard"] else "not heard")
        print(f"  {d['name']:18s} {d['bus']:8s} node {d['node_id']:3d}  {state}")
    print(f"EMCY: {len(s['emcy'])}")
    for e in s["emcy"]:
        print(f"  {e['timestamp_s']:17.6f} {e['device']}: 0x{e['error_code']:04x} {e['description']}, register "
              f"0x{e['error_register']:02x} {', '.join(e['register_bits']) or '-'}")
    print("frames: " + (", ".join(f"{k} {v}" for k, v in s["frames"].items()) or "none"))
    for bus, c in s["errors"].items():
        print(f"  {bus}: {c['error_frames']} error frames, {c['undecoded_frames']} undecoded, state "
              f"{c['state'] or 'not reported'}")
    for p in s["problems"]:
        print(f"problem: {p}")
    if any(p.endswith("not heard") for p in s["problems"]):
        print("check the devices' power and wiring; start the side's real-time node (or `teleop sim-hw`) so "
              "that the drives send heartbeats and TPDOs")
