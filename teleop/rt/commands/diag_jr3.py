"""`teleop diag jr3 --config FILE [--zero] [--raw] [--samples N --json]`: the wrench in physical units."""

from __future__ import annotations

import argparse
import json
import sys

from teleop.rt.commands.diag_hal_options import add_hal_options, lines_every, load_hal_config

EXAMPLE = """example:
  teleop diag jr3 --config config/hardware/slave_can.toml --zero           zero, then live, a line per 0.1 s
  teleop diag jr3 --config config/hardware/master_can.toml --raw --samples 100 --json

The tool's weight is removed with the arm's pose (the drives read, never enabled). Over CAN, where no drive
answers (the JR3 alone on its bus) or with --raw, only the JR3 and its bus are set up and the wrench is
the calibrated one, tool weight included. Exit codes: 0 samples came without a fault, 1 the JR3 did not answer
or reported a fault (saturation, reboot, no sample), 2 a bad option or config."""


def register(sub) -> None:
    p = sub.add_parser("jr3", help="the JR3's wrench [N, N m] in the sensor frame; --zero zeroes its offset",
                       description=__doc__.splitlines()[0], epilog=EXAMPLE,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_hal_options(p)
    p.add_argument("--zero", action="store_true",
                   help="zero the sensor's offset before reading: its load now reads as 0 (default: off)")
    p.add_argument("--raw", action="store_true",
                   help="never remove the tool's weight; reads the JR3 alone (default: off, removed where the "
                        "arm's pose is read and hardware.jr3.tool_mass_kg > 0)")
    p.set_defaults(func=run)


def _line(result: dict) -> str:
    w = result["wrench"]
    text = "no sample" if w is None else "  ".join(f"{k} {v:+9.3f}" for k, v in w.items())
    return text + (f"  errors: {'; '.join(result['errors'])}" if result["errors"] else "")


def jr3_hardware(hw, config_path, compensated: bool):
    """RobotHardware for the JR3: the whole side with its model (compensated), else only what the JR3 needs
    (over CAN: the JR3 and its bus; the I/O board serves the JR3 with the joints)."""
    from teleop.drivers.robot_hardware import RobotHardware

    if compensated:
        from teleop.rt.sim_hw_runner import side_model_and_home

        return RobotHardware.from_config(hw, side_model_and_home(hw, config_path)[0])
    if hw.transport == "can":
        from teleop.rt.hal_readout import jr3_only_config

        return RobotHardware.from_config(jr3_only_config(hw))
    return RobotHardware.from_config(hw)


def run(args) -> int:
    from teleop.errors import HardwareError
    from teleop.rt.hal_readout import WallClock, read_jr3

    hw = load_hal_config(args)
    compensated = not args.raw and hw.jr3.tool_mass_kg > 0
    notes = []
    if args.samples is None:
        print(f"{args.config}: JR3 wrench [N, N m], sensor frame; Ctrl-C ends", flush=True)
    live = None if args.samples is not None else (lambda r: print(_line(r), flush=True))

    def attempt(compensated: bool) -> dict:
        hardware = jr3_hardware(hw, args.config, compensated)
        try:
            return read_jr3(hardware, WallClock(hw.period_ns), args.samples, zero=args.zero, needs_pose=compensated,
                            on_line=live, line_every=lines_every(hw.period_ns))
        finally:
            hardware.shutdown()

    try:
        try:
            result = attempt(compensated)
        except HardwareError as exc:
            if not (compensated and hw.transport == "can"):
                raise
            # the drives did not answer the set-up: the JR3 alone, without the arm's pose
            notes.append(f"tool weight not removed: {exc}")
            compensated = False
            result = attempt(False)
    except HardwareError as exc:
        result = {"wrench": None, "cycles": 0, "fresh_cycles": 0, "errors": [f"set-up: {exc}"], "ok": False}
    if args.json:
        print(json.dumps({"config": str(args.config), "side": hw.side, "transport": hw.transport,
                          "tool_gravity_removed": compensated, "zeroed": args.zero and result["ok"], "notes": notes,
                          **result}))
    else:
        out = sys.stdout if result["ok"] else sys.stderr
        for note in notes:
            print(f"note: {note}", file=out)
        print(_line(result))
        print(f"{result['cycles']} cycles, {result['fresh_cycles']} JR3 samples, tool weight "
              f"{'removed' if compensated else 'included'}"
              + ("" if result["ok"] else "; FAILED: check the JR3's power, cable and address (node id, bus, "
                                         "board port) against the config; a saturated axis: unload the sensor"),
              file=out)
    return 0 if result["ok"] else 1
