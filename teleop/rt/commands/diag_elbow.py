"""`teleop diag elbow --config FILE [--samples N --json]`: the operator's arm from the elbow tracker, and its psi."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

from teleop.errors import ConfigError

EXAMPLE = """example (a master hardware file whose [hardware.elbow_tracker] table is filled in; the shipped ones
have it commented out):
  teleop diag elbow --config my_master_io_board.toml                 live, a line per 0.1 s
  teleop diag elbow --config my_master_can.toml --samples 2000 --json

Listens where hardware.elbow_tracker says (--port overrides its local_port) and shows what the master would
send as psi: the operator's swivel angle in the slave's definition (the master config's [elbow] section),
held where the arm is near its swivel singularity. Nothing else of the side is set up. Exit codes: 0 complete
samples came, 1 none did (check the tracker's address and port), 2 a bad option or config."""


def register(sub) -> None:
    p = sub.add_parser("elbow", help="the elbow tracker: the operator's shoulder, elbow, wrist and psi",
                       description=__doc__.splitlines()[0], epilog=EXAMPLE,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", type=Path, required=True,
                   help="a master hardware file with [hardware.elbow_tracker] (default: none, required)")
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help="run N cycles, print one summary and exit (default: none, a live readout until Ctrl-C)")
    p.add_argument("--port", type=int, default=None,
                   help="listen on this UDP port instead of elbow_tracker.local_port (default: the file's)")
    p.add_argument("--json", action="store_true",
                   help="with --samples: print exactly one JSON object (default: human-readable)")
    p.set_defaults(func=run)


def _load(args):
    from teleop.controllers.master_params import MasterConfig
    from teleop.drivers.hardware_config import load_hardware_config, read_toml_file, robot_config_path
    from teleop.schema import build

    if args.samples is not None and args.samples < 1:
        raise ConfigError(f"--samples = {args.samples}: allowed an integer >= 1 (or none: a live readout)")
    if args.json and args.samples is None:
        raise ConfigError("--json: needs --samples N (a live readout prints lines until Ctrl-C)")
    if args.port is not None and not 0 <= args.port <= 65535:
        raise ConfigError(f"--port = {args.port}: allowed 0 to 65535")
    hw = load_hardware_config(args.config)
    if hw.elbow_tracker is None:
        raise ConfigError(f"{args.config}: no [hardware.elbow_tracker] table; this side has no elbow tracker")
    robot = robot_config_path(args.config, hw)
    master = build(MasterConfig, read_toml_file(robot), str(robot))
    tracker_cfg = hw.elbow_tracker
    if args.port is not None:
        tracker_cfg = dataclasses.replace(tracker_cfg, local_port=args.port)
    return hw, tracker_cfg, master.elbow


def _deg(x) -> float | None:
    return None if x is None or not math.isfinite(x) else round(math.degrees(x), 3)


def run(args) -> int:
    from teleop.controllers.operator_swivel import OperatorSwivel
    from teleop.drivers.elbow_tracker import ElbowTracker
    from teleop.errors import HardwareError
    from teleop.rt.commands.diag_hal_options import lines_every
    from teleop.rt.hal_readout import WallClock

    hw, tracker_cfg, elbow = _load(args)
    tracker = ElbowTracker(tracker_cfg)
    swivel = OperatorSwivel(elbow)
    try:
        tracker.configure()
    except HardwareError as exc:
        print(f"teleop diag elbow: error: {exc}", file=sys.stderr)
        return 1
    clock = WallClock(hw.period_ns)
    every = lines_every(hw.period_ns)
    if args.samples is None:
        host, port = tracker.address
        print(f"{args.config}: elbow tracker {tracker_cfg.tracker_host} -> {host}:{port}; Ctrl-C ends", flush=True)
    k = 0
    reading = None
    try:
        while args.samples is None or k < args.samples:
            t = clock.clock(k)
            clock.wait_until(t)
            reading = tracker.read(t, hw.period_ns)
            swivel.update(reading.p_shoulder_m, reading.p_elbow_m, reading.p_wrist_m, reading.fresh, hw.period_ns)
            k += 1
            if args.samples is None and k % every == 0:
                print(_line(reading, swivel), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        tracker.shutdown()
    elapsed_s = k * hw.period_ns * 1e-9
    samples = tracker.counters["samples"]
    result = {"config": str(args.config), "cycles": k, "samples": samples,
              "rate_hz": round(samples / elapsed_s, 1) if elapsed_s > 0 else None,
              "fresh": bool(reading is not None and reading.fresh), "psi_sent_deg": _deg(swivel.psi_rad),
              "operator_psi_deg": _deg(swivel.measured_psi_rad), "held": swivel.held,
              "singular_distance_mm": None if not math.isfinite(swivel.singular_distance_m)
              else round(1000 * swivel.singular_distance_m, 1),
              "counters": dict(tracker.counters), "ok": samples > 0}
    if reading is not None and samples:
        result.update(p_shoulder_m=list(reading.p_shoulder_m), p_elbow_m=list(reading.p_elbow_m),
                      p_wrist_m=list(reading.p_wrist_m))
    if args.json:
        print(json.dumps(result))
    else:
        out = sys.stdout if result["ok"] else sys.stderr
        print(f"{k} cycles, {samples} complete samples ({result['rate_hz']} Hz); psi sent "
              f"{result['psi_sent_deg']} deg; drops {_drops(tracker.counters)}"
              + ("" if result["ok"] else "; FAILED: no sample: check the tracker's address and port against "
                                         "hardware.elbow_tracker"), file=out)
    return 0 if result["ok"] else 1


def _drops(counters: dict) -> str:
    drops = {k[len("dropped_"):]: v for k, v in counters.items() if k.startswith("dropped_") and v}
    return ", ".join(f"{k} {v}" for k, v in drops.items()) or "none"


def _line(reading, swivel) -> str:
    if swivel.psi_rad is None:
        return "no sample yet"
    state = "held (near the swivel singularity or no fresh sample)" if swivel.held else "following"
    return (f"psi sent {math.degrees(swivel.psi_rad):+8.2f} deg  operator {_deg(swivel.measured_psi_rad)} deg  "
            f"singular distance {1000 * swivel.singular_distance_m:6.1f} mm  {state}")
