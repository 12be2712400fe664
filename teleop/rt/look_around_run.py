"""`teleop sim look-around`: the camera head following the operator's head (teleop/rt/look_around.py), its
report (report.json, and --json: one object) and a plot of the head's and the cameras' angles.

The arms are the whole lockstep simulation's (--master, --slave, --sim, --set as for the other scenarios); the
camera head and the HMD tracker come from the slave's and the master's hardware files (`[hardware.camera_head]`,
`[hardware.hmd]`). Exit 0 when the run completed, 1 when a side or the camera head faulted (the report says
why), 2 for a usage or config error.
"""

from __future__ import annotations

import json
import math
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np

from teleop.errors import ConfigError, RunAborted, SimulationError
from teleop.rt.output_paths import output_folder

SCENARIO = "look-around"
_SUMMARY_KEYS = ("camera_head_error_deg_rms", "camera_head_error_deg_max", "camera_head_latency_ms_p50",
                 "camera_head_latency_ms_p99")


def add_options(p) -> None:
    """The options only look-around reads (on the `teleop sim` parser)."""
    from teleop.rt.config import SHIPPED_CONFIG_DIR

    p.add_argument("--slave-hardware", type=Path, default=SHIPPED_CONFIG_DIR / "hardware" / "slave_can.toml",
                   help="look-around: the slave's hardware file with [hardware.camera_head] (default: "
                        "config/hardware/slave_can.toml)")
    p.add_argument("--master-hardware", type=Path, default=SHIPPED_CONFIG_DIR / "hardware" / "master_can.toml",
                   help="look-around: the master's hardware file with [hardware.hmd] (default: "
                        "config/hardware/master_can.toml)")
    p.add_argument("--head-motion", default=SCENARIO, metavar="SCRIPT|FILE.csv",
                   help="look-around: the operator's head, 'look-around' (scan, then quick turns), 'quick-turns', "
                        "or a CSV recording t_s,w,x,y,z (default: look-around)")


def _device(path: Path, key: str):
    from teleop.drivers.hardware_config import load_hardware_config

    cfg = getattr(load_hardware_config(path), key)
    if cfg is None:
        raise ConfigError(f"{path}: no [hardware.{key}] table; look-around needs one")
    return cfg


def run(args) -> int:
    from teleop.rt.lockstep import cycles_for
    from teleop.rt.look_around import build_look_around
    from teleop.rt.sim_run_configs import load_sim_run_configs
    from teleop.sim_hw.head_motion import SCRIPTS, HeadMotion

    master, slave, sim, _, warnings = load_sim_run_configs(args)
    head = _device(args.slave_hardware, "camera_head")
    hmd = _device(args.master_hardware, "hmd")
    motion = HeadMotion(args.head_motion) if args.head_motion in SCRIPTS else HeadMotion.from_csv(args.head_motion)
    duration = motion.duration_s if args.duration is None else args.duration
    period_s = slave.loop.period_ns * 1e-9
    n = cycles_for(duration, period_s)
    out = args.out or Path("runs") / f"{SCENARIO}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    output_folder(out)
    bar = None
    if not args.json and duration > 3.0:
        from teleop.rt.progress import ProgressBar

        bar = ProgressBar(SCENARIO, period_s=period_s)
    failed = None
    t0 = time.perf_counter()
    simulation, vision = build_look_around(master, slave, sim, motion, head, hmd, duration, n)
    with vision:
        try:
            record = simulation.run(n, bar.update if bar is not None else None)
        except (RunAborted, SimulationError) as exc:  # the arms' plants or the camera head could not go on
            failed, record = str(exc), getattr(exc, "record", None)
        counters = {"hmd": dict(vision.master.hmd.counters), "camera_head": dict(vision.slave.drives.counters),
                    "link_lost": simulation.link_ms.lost + simulation.link_sm.lost}
    wall = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    ran = vision.cycles
    report = {"scenario": SCENARIO, "head_motion": motion.name, "seed": sim.seed, "processes": 1,
              "sim_time_s": round(ran * period_s, 6), "wall_time_s": round(wall, 3),
              "realtime_factor": round(ran * period_s / wall, 3) if wall > 0 else None,
              "link_delay_cycles": sim.link.delay_cycles, "hmd_rate_hz": hmd.rate_hz,
              "camera_head_cycle_divider": head.cycle_divider}
    files = []
    if ran >= 2:
        vision_record = vision.record.trim(ran)
        report.update(vision_record.summary())
        files.append(str(_plot(vision_record, out / "camera_head.png")))
    if record is not None and record.n_cycles >= 2:
        report["tool_motion_max_mm"] = _tool_motion_max_mm(record)
    faults = simulation.faults()
    if failed is not None:
        faults.append({"side": "slave", "t_s": round(ran * period_s, 6), "message": failed})
    report["faults"] = faults
    report["counters"] = counters
    report["out"] = str(out)
    report["warnings"] = warnings
    report["files"] = files
    report = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in report.items()}
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    if args.json:
        print(json.dumps(report))
    else:
        _print_summary(report)
    if faults:
        print(f"teleop sim: error: {faults[0]['side']}: {faults[0]['message']}; the report is in {out}/",
              file=sys.stderr)
        return 1
    return 0


def _tool_motion_max_mm(record) -> float:
    """How far the slave's tool moved from its first pose [mm]: the arms hold still while the head looks around."""
    p = record.slave_p_tool_m
    return round(float(np.max(np.linalg.norm(p - p[0], axis=1))) * 1e3, 3)


def _fmt(v, unit: str) -> str:
    return "n/a" if v is None else f"{v:g} {unit}"


def _print_summary(r: dict) -> None:
    print(f"{r['scenario']} ({r['head_motion']}): {r['sim_time_s']:.1f} s simulated in {r['wall_time_s']:.1f} s "
          f"({r['realtime_factor']}x real time), seed {r['seed']}")
    if r.get("tool_motion_max_mm") is not None:
        print(f"  the arms, the hand holding still: slave tool moved at most {r['tool_motion_max_mm']:g} mm")
    if "camera_head_error_deg_rms" in r:
        print(f"  pointing error (operator's head vs. cameras) rms {_fmt(r['camera_head_error_deg_rms'], 'deg')}, "
              f"max {_fmt(r['camera_head_error_deg_max'], 'deg')}")
        print(f"  head-motion-to-camera latency p50 {_fmt(r['camera_head_latency_ms_p50'], 'ms')}, "
              f"p99 {_fmt(r['camera_head_latency_ms_p99'], 'ms')} ({r['camera_head_latency_samples']} samples)")
        print(f"  trajectory peaks: velocity {r['camera_head_target_velocity_max_deg_s']} deg/s, acceleration "
              f"{r['camera_head_target_acceleration_max_deg_s2']} deg/s^2 (pan, tilt, roll)")
    for f in r["faults"]:
        print(f"  FAULT ({f['side']}): {f['message']}")
    print(f"  wrote {r['out']}/ (report.json, {len(r['files'])} files)")


def _plot(record, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 7))
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 1, sharex=True)
    for i, name in enumerate(("pan", "tilt", "roll")):
        ax = axes[i]
        ax.plot(record.t_s, np.degrees(record.head_rad[:, i]), label="operator's head", lw=1.0)
        ax.plot(record.t_s, np.degrees(record.camera_rad[:, i]), label="camera head (measured)", lw=1.0)
        ax.set_ylabel(f"{name} [deg]")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[3].plot(record.t_s, record.error_deg, lw=1.0, color="k")
    axes[3].set_ylabel("pointing error [deg]")
    axes[3].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    return path
