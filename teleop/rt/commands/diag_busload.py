"""`teleop diag busload --config FILE [--json]`: each CAN bus's devices, frames per second and load."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("busload", help="per CAN bus: devices, frames per second, best- and worst-case load",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  teleop diag busload --config config/hardware/slave_can.toml --json\n"
                              "exit codes: 0 every bus within 70 % worst case, 2 a bad or overloaded file (every "
                              "bus's load named)")
    p.add_argument("--config", type=Path, required=True, help="a hardware file, e.g. config/hardware/slave_can.toml (default: none, required)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Exit 0 when every bus is within MAX_BUS_LOAD; an overloaded file is refused by the loader (exit 2, naming
    every bus's load)."""
    from teleop.drivers.bus_load import bus_loads
    from teleop.drivers.hardware_config import MAX_BUS_LOAD, load_hardware_config

    hw = load_hardware_config(args.config)
    loads = bus_loads(hw)
    max_load = max((b.load_worst for b in loads), default=0.0)
    if args.json:
        print(json.dumps({"config": str(args.config), "transport": hw.transport, "period_ns": hw.period_ns,
                          "limit": MAX_BUS_LOAD, "buses": [b.as_dict() for b in loads], "max_load": max_load}))
        return 0
    if not loads:
        print(f"{args.config}: transport {hw.transport!r}, no CAN bus")
        return 0
    print(f"{args.config}: {len(loads)} CAN buses, cycle {hw.period_ns / 1e6:g} ms, limit {100 * MAX_BUS_LOAD:.0f} % "
          "worst case (SYNC, PDOs, JR3 frames, heartbeats; EMCY/SDO/NMT are events, not counted)")
    for b in loads:
        print(f"  {b.name:8s} {b.bitrate / 1e6:g} Mbit/s  {b.frames_per_s:7.0f} frames/s  load "
              f"{100 * b.load_best:5.1f} - {100 * b.load_worst:5.1f} %   {', '.join(b.devices)}")
    print(f"  max worst-case load {100 * max_load:.1f} %")
    return 0
