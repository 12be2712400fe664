"""`teleop sim SCENARIO`: the paper's experiments on the simulated hardware, in lockstep on a virtual clock.

Writes into DIR (default runs/<scenario>-<time>/): recording.mcap (every cycle, Foxglove-readable: each core's own
telemetry channels as its node's recorder writes them, and the simulation's truth on /sim/... channels;
teleop.rt.recording), PNG plots in the style of the paper's Figs. 11-14, report.json; prints a short summary or,
with --json, one JSON object.
Exit code 1 when a side faulted, else 0. A core's fault (its UnsafeCommand, a device fault) moves that side to
its safe state and the run goes on, as a node stays in FAULT; a simulated device that cannot go on (a plant that
became non-finite) ends the run there (`failed`). `faults` lists both: side, time, message.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from datetime import datetime
from pathlib import Path

from teleop.errors import ConfigError, RunAborted
from teleop.rt.commands.options import add_config_file_options
from teleop.rt.output_paths import output_folder


EXIT_RUN_FAILED = 1  # the run started and a side stopped it (a check failed); 2 is a usage/config error


def register(sub) -> None:
    from teleop.rt import look_around_run
    from teleop.sim_hw.scenarios import SCENARIOS

    p = sub.add_parser("sim", help="run one of the paper's experiments in the lockstep simulation")
    p.add_argument("scenario", choices=sorted((*SCENARIOS, look_around_run.SCENARIO)),
                   help="free-space, exploration, screwing, workspace-edge, cone-touch, or look-around (the camera "
                        "head following the operator's head)")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the whole script)")
    p.add_argument("--seed", type=int, default=None, help="seed of every random source (default: sim.toml's seed)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a config value (master.*, slave.*, else the simulation's); repeatable "
                        "(default: none)")
    add_config_file_options(p, sim="the simulation's config; a missing file means every default")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: runs/<scenario>-<time>/)")
    p.add_argument("--no-recording", action="store_true", help="skip the MCAP file, faster (default: written)")
    p.add_argument("--no-reach-check", action="store_true",
                   help="run even when the scenario's targets leave the arm's reach (default: refused before the run)")
    p.add_argument("--processes", type=int, choices=(1, 2), default=None,
                   help="2: master and slave sides on two cores, the same record bit for bit "
                        "(default: 2 where there are two CPUs, else 1)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    look_around_run.add_options(p)
    p.set_defaults(func=run)


def _finite_or_none(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def run(args) -> int:
    if args.scenario == "look-around":
        from teleop.rt.look_around_run import run as run_look_around

        return run_look_around(args)
    from teleop.rt.lockstep import LockstepSimulation
    from teleop.rt.sim_run_configs import load_sim_run_configs
    from teleop.sim_hw.scenarios import SCENARIOS

    warn = None if args.json else (lambda w: print(f"teleop sim: warning: {w}", file=sys.stderr))
    master, slave, sim, args.sets, warnings = load_sim_run_configs(args, warn)
    scenario = SCENARIOS[args.scenario]
    duration = scenario.duration_s if args.duration is None else args.duration

    simulation = LockstepSimulation(master, slave, sim, scenario)
    try:
        return _run(args, simulation, master, slave, sim, scenario, duration, warnings)
    finally:
        simulation.close()  # the HAL's sockets and buses, with sim.hardware = "io_board" or "can"


def _run(args, simulation, master, slave, sim, scenario, duration, warnings) -> int:
    from teleop.rt.lockstep import cycles_for
    from teleop.sim_hw.elbow_metrics import summarize_elbow
    from teleop.sim_hw.metrics import summarize
    from teleop.sim_hw.passivity_metrics import summarize_passivity
    from teleop.sim_hw.wall_metrics import summarize_walls

    if not args.no_reach_check:
        from teleop.sim_hw.reachability import first_unreachable

        names = tuple(j.name for j in slave.robot.joints)
        miss = first_unreachable(simulation.slave.configuration_control, simulation.slave.home_q(), scenario,
                                 names, until_s=duration)
        if miss is not None:
            raise ConfigError(f"{miss.describe(scenario.name)}; choose another robot.home_q_rad in {args.slave} "
                              "(or run it anyway with --no-reach-check)")
    out = args.out or Path("runs") / f"{scenario.name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    output_folder(out)
    n = cycles_for(duration, simulation.period_s)
    progress = None
    if n * simulation.period_s > 3.0 and not args.json:
        from teleop.rt.progress import ProgressBar

        bar = ProgressBar(scenario.name, period_s=simulation.period_s)
        progress = bar.update
    processes = args.processes or (2 if len(os.sched_getaffinity(0)) >= 2 else 1)
    failed = None
    t0 = time.perf_counter()
    try:
        if processes == 2:
            from teleop.rt.lockstep_parallel import run_parallel

            record = run_parallel(simulation, n, progress)
        else:
            record = simulation.run(n, progress)
    except RunAborted as exc:  # keep what ran: recording, plots and report up to the failing cycle
        record, failed = exc.record, exc
    wall = time.perf_counter() - t0
    if progress is not None:
        bar.close()
    record.metadata.update({"master_config": str(args.master), "slave_config": str(args.slave),
                            "sim_config": str(args.sim), "overrides": " ".join(args.sets)})
    ran_s = record.n_cycles * simulation.period_s
    report = {"scenario": scenario.name, "seed": sim.seed, "processes": processes,
              "sim_time_s": round(ran_s, 6),
              "wall_time_s": round(wall, 3), "realtime_factor": round(ran_s / wall, 3) if wall > 0 else None}
    if failed is not None:
        report["failed"] = {"cycle": failed.cycle, "t_s": round(failed.t_s, 6), "side": failed.side,
                            "reason": failed.reason}
    plottable = record.n_cycles >= 2
    if plottable:
        report.update(summarize(record, simulation.R_slave_master, simulation.period_s,
                                simulation.link_ms.lost + simulation.link_sm.lost))
        report.update(summarize_walls(record, simulation.master.lo, simulation.master.hi, simulation.period_s))
        report.update(summarize_passivity(record, simulation.period_s))
        report["passivity_enabled"] = sim.passivity.enabled
        report.update(summarize_elbow(record, scenario, simulation.period_s))
    # every core's fault, and the abort that ended the run, as a list (a node's fault log reads the same)
    report["faults"] = simulation.faults() + ([] if failed is None else [
        {"side": failed.side, "t_s": round(failed.t_s, 6), "message": failed.reason, "ended_run": True}])
    report["out"] = str(out)
    report["warnings"] = warnings
    files = []
    if not args.no_recording:  # both cores' channels as their nodes record them, and the /sim truth
        from teleop.rt.recording import write_recording

        files.append(str(write_recording(simulation.run_records, out / "recording.mcap", record.metadata,
                                         record.n_cycles).path))
    if plottable:
        from teleop.rt.sim_plots import plot_run

        files += [str(p) for p in plot_run(record, out, simulation.R_slave_master, screw=scenario.name == "screwing")]
    report["files"] = files
    report = {k: _finite_or_none(v) for k, v in report.items()}
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    if args.json:
        print(json.dumps(report))
    else:
        _print_summary(report, sys.stdout)
    if failed is not None:  # the one line, after the report is safe on disk
        print(f"teleop sim: error: {failed}; the run up to it is in {out}/", file=sys.stderr)
        return EXIT_RUN_FAILED
    if report["faults"]:
        first = report["faults"][0]
        print(f"teleop sim: error: {first['side']} faulted at t = {first['t_s']:.3f} s and went to its safe state: "
              f"{first['message']}; the run is in {out}/", file=sys.stderr)
        return EXIT_RUN_FAILED
    return 0


def _fmt(value, unit="", digits=2):
    return "n/a" if value is None else f"{value:.{digits}f}{unit}"


def _xyz(values, unit: str) -> str:
    """x/y/z figures of one quantity, or n/a where its phase did not occur."""
    return "n/a" if values is None else "/".join(f"{v:.2f}" for v in values) + f" {unit}"


def _print_summary(r: dict, stream) -> None:
    if "position_rms_mm" not in r:  # aborted before two cycles: nothing to summarise
        print(f"{r['scenario']}: stopped after {r['sim_time_s']:.3f} s simulated", file=stream)
        return
    print(f"{r['scenario']}: {r['sim_time_s']:.1f} s simulated in {r['wall_time_s']:.1f} s "
          f"({r['realtime_factor']:.2f}x real time, {r['processes']} process{'es' if r['processes'] > 1 else ''}), "
          f"seed {r['seed']}", file=stream)
    print(f"  free space {r['free_space_s']:.1f} s: position rms {_fmt(r['position_rms_mm'], ' mm')}, "
          f"max {_fmt(r['position_max_mm'], ' mm')}; orientation rms {_fmt(r['orientation_rms_deg'], ' deg')}",
          file=stream)
    print(f"  contact {r['contact_s']:.1f} s: peak force {_fmt(r['peak_contact_force_n'], ' N')}, force tracking "
          f"rms {_fmt(r['force_tracking_rms_n'], ' N')} ({_fmt(100 * r['force_tracking_relative'] if r['force_tracking_relative'] is not None else None, ' %', 1)} of peak), "
          f"stable {'n/a (no contact phase to judge)' if r['contact_stable'] is None else r['contact_stable']}",
          file=stream)
    print(f"  operator in free space (x/y/z): force felt, drift removed, rms {_xyz(r['free_space_force_rms_n'], 'N')}, "
          f"peak {_xyz(r['free_space_force_peak_n'], 'N')}; torque rms {_xyz(r['free_space_torque_rms_nm'], 'N m')}, "
          f"peak {_xyz(r['free_space_torque_peak_nm'], 'N m')}", file=stream)
    print(f"  slave in contact (x/y/z): torque rms {_xyz(r['contact_torque_rms_nm'], 'N m')}, "
          f"peak {_xyz(r['contact_torque_peak_nm'], 'N m')}", file=stream)
    print(f"  passivity layer {'on' if r['passivity_enabled'] else 'off (observers only)'}: observed energy min "
          f"{_fmt(r['passivity_energy_min_j'], ' J', 4)}, drift max {_fmt(r['position_drift_max_mm'], ' mm')}, at "
          f"the end {_fmt(r['position_drift_end_mm'], ' mm')}", file=stream)
    print(f"  elbow psi rms {_fmt(r['elbow_rms_deg'], ' deg', 3)}; screw turns {r['screw_turns']:.2f}; "
          f"link lost {r['link_lost']}", file=stream)
    if "tool_motion_max_mm" in r:  # a scenario with the operator's elbow tracked
        print(f"  operator's elbow followed: psi rms {_fmt(r['elbow_rms_deg'], ' deg')}, max "
              f"{_fmt(r['elbow_max_deg'], ' deg')}; tool moved at most {_fmt(r['tool_motion_max_mm'], ' mm', 3)} "
              f"meanwhile; psi held {r['psi_held_s']:.2f} s near the operator's swivel singularity (closest "
              f"{_fmt(r['operator_swivel_distance_min_mm'], ' mm', 1)}); largest psi step per cycle: target "
              f"{r['psi_target_step_max_deg']:.3f} deg, sent {r['psi_sent_step_max_deg']:.3f} deg", file=stream)
    print(f"  master: handle beyond a wall by at most {r['wall_penetration_max_mm']:.2f} mm "
          f"({len(r['walls'])} wall contacts), off its reference by at most {r['handle_tracking_max_mm']:.2f} mm",
          file=stream)
    for fault in r["faults"]:
        what = "the run ended there" if fault.get("ended_run") else "its safe state from then on"
        print(f"  FAULT ({fault['side']}, t = {fault['t_s']:.3f} s, {what}): {fault['message']}", file=stream)
    print(f"  wrote {r['out']}/ (report.json, {len(r['files'])} files)", file=stream)
