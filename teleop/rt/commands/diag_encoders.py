"""`teleop diag encoders --config FILE [--samples N --json]`: every joint's angle, read without power."""

from __future__ import annotations

import json
import sys

from teleop.rt.commands.diag_hal_options import add_hal_options, lines_every, load_hal_config

EXAMPLE = """example:
  teleop diag encoders --config config/hardware/master_can.toml               live, a line per 0.1 s, Ctrl-C ends
  teleop diag encoders --config config/hardware/slave_io_board.toml --samples 200 --json

The drives are configured (CAN: SDO set-up, NMT START, SYNC each cycle) and never enabled: no power stage is on.
Exit codes: 0 every joint read without a fault, 1 a device did not answer or reported a fault, 2 a bad option or
config."""


def register(sub) -> None:
    import argparse

    p = sub.add_parser("encoders", help="joint angles [rad] from the encoders, amplifiers off",
                       description=__doc__.splitlines()[0], epilog=EXAMPLE,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_hal_options(p)
    p.set_defaults(func=run)


def _line(result: dict) -> str:
    return "  ".join(f"{name} {'-' if q is None else f'{q:+.5f}'}" for name, q in result["q_rad"].items()) + (
        f"  errors: {'; '.join(result['errors'])}" if result["errors"] else "")


def run(args) -> int:
    from teleop.drivers.robot_hardware import RobotHardware
    from teleop.errors import HardwareError
    from teleop.rt.hal_readout import WallClock, read_encoders

    hw = load_hal_config(args)
    hardware = RobotHardware.from_config(hw)
    try:
        if args.samples is None:
            print(f"{args.config}: {hw.n_joints} joints [rad], amplifiers off; Ctrl-C ends", flush=True)
        result = read_encoders(hardware, WallClock(hw.period_ns), args.samples,
                               on_line=None if args.samples is not None else lambda r: print(_line(r), flush=True),
                               line_every=lines_every(hw.period_ns))
    except HardwareError as exc:
        result = {"q_rad": {name: None for name in hardware.names}, "cycles": 0, "fresh_cycles": 0,
                  "errors": [f"set-up: {exc}"], "ok": False}
    finally:
        hardware.shutdown()
    # over CAN, what each drive said it is at set-up (segmented SDO uploads of 0x1008 and 0x100A)
    drives = getattr(hardware.transport, "identities", {})
    if args.json:
        print(json.dumps({"config": str(args.config), "side": hw.side, "transport": hw.transport, **result,
                          "drives": drives}))
    else:
        print(_line(result))
        for name, ident in drives.items():
            if ident["device_name"] is not None or ident["software_version"] is not None:
                print(f"{name}: {ident['device_name'] or '(no device name)'}, software "
                      f"{ident['software_version'] or '(not given)'}")
        print(f"{result['cycles']} cycles, {result['fresh_cycles']} with every joint new"
              + ("" if result["ok"] else "; FAILED: check the named device's power, cable and address (node id, "
                                         "bus, board port) against the config"),
              file=sys.stdout if result["ok"] else sys.stderr)
    return 0 if result["ok"] else 1
