"""`teleop bench control [--json]`: time both sides' control steps against the budgets of DESIGN.md section 11."""

from __future__ import annotations

import json

from teleop.rt.commands.options import add_config_file_options
from teleop.rt.config import load_master_config, load_slave_config

MIN_STEPS = 10000


def _integer_option(option: str, allowed: str, ok, why: str = ""):
    """An argparse type: an integer for which ok(n) holds, else an error naming the option, value and range."""
    import argparse

    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} = {text!r}: expected an integer, allowed {allowed}") from None
        if not ok(n):
            raise argparse.ArgumentTypeError(f"{option} = {n}: allowed {allowed}{why}")
        return n

    return parse


_steps = _integer_option("--steps", f">= {MIN_STEPS}", lambda n: n >= MIN_STEPS, " (percentiles need the samples)")
_repeats = _integer_option("--repeat", "1 to 20", lambda n: 1 <= n <= 20)


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks (not timed tests): control, sim, link, loop, recorder, hal, canbus, "
                                          "cycle, soak, camera-head, video, trackers, sim-hw")
    which = p.add_subparsers(dest="bench", required=True)
    c = which.add_parser("control", help="master and slave control steps: p50/p99 and the Pinocchio floor")
    add_config_file_options(c, sim=None)
    c.add_argument("--steps", type=_steps, default=MIN_STEPS, help=f"steps per side (>= {MIN_STEPS}; default: {MIN_STEPS})")
    c.add_argument("--no-rt", action="store_true", help="time under normal scheduling, no SCHED_FIFO or mlockall (default: real-time scheduling)")
    c.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    m = which.add_parser("sim", help="real-time factor of the lockstep simulation, per scenario")
    add_config_file_options(m)
    m.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per scenario (> 0; default: 5)")
    m.add_argument("--repeat", type=_repeats, default=3,
                   help="runs of each scenario and mode; the median and the best are reported (1-20; default: 3)")
    m.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    from teleop.rt.commands import bench_link_options

    bench_link_options.register(which)
    from teleop.rt import bench_loop

    bench_loop.add_parser(which)
    r = which.add_parser("recorder", help="the 1 kHz loop's hand-off to the recorder process: push time, records")
    r.add_argument("--seconds", type=float, default=10.0, help="real-time seconds at 1 kHz (> 0; default: 10)")
    r.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    from teleop.rt.commands import bench_hal_command

    bench_hal_command.register(which)
    from teleop.rt.commands import bench_canbus_command

    bench_canbus_command.register(which)
    from teleop.rt import bench_soak

    bench_soak.add_parser(which)
    y = which.add_parser("cycle", help="each node's whole cycle (HAL, link, core, recorder) against the simulators")
    y.add_argument("--seconds", type=float, default=10.0, help="seconds both nodes run (> 0; default: 10)")
    y.add_argument("--isolate", choices=("master", "slave"), default=None,
                   help="that node's loop alone on the last CPU, every other process on the others (default: none, "
                        "each node with its simulator on a CPU of their own)")
    y.add_argument("--shared", action="store_true",
                   help="the scheduler places all six processes (default: each node with its simulator on a CPU of "
                        "their own)")
    y.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    from teleop.rt.commands import bench_camera_head_command

    bench_camera_head_command.register(which)
    from teleop.rt.commands import bench_video_command

    bench_video_command.register(which)
    from teleop.rt.commands import bench_trackers_command

    bench_trackers_command.register(which)
    from teleop.rt.commands import bench_sim_hw_command

    bench_sim_hw_command.register(which)
    p.set_defaults(func=run)


def run_recorder(args) -> int:
    import sys

    from teleop.rt import bench_recorder

    if not args.seconds > 0:
        print(f"teleop bench recorder: error: --seconds = {args.seconds}: allowed > 0", file=sys.stderr)
        return 2
    result = bench_recorder.run(args.seconds)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"recorder hand-off over {result['cycles']} cycles at 1 kHz ({result['record_bytes']} B records): "
              f"push p50 {result['push_ns_p50'] / 1e3:.1f} us, p99 {result['push_ns_p99'] / 1e3:.1f} us, "
              f"max {result['push_ns_max'] / 1e3:.1f} us; records {result['records']} of {result['cycles']}, "
              f"dropped {result['dropped']}")
    return 0 if result["ok"] else 1


def run_cycle(args) -> int:
    import math

    from teleop.errors import ConfigError
    from teleop.rt import bench_cycle
    from teleop.rt.progress import ProgressBar

    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise ConfigError(f"--seconds = {args.seconds!r}: allowed a finite number > 0")
    with ProgressBar("bench cycle", period_s=0.1) as bar:  # units of 0.1 s of the run
        result = bench_cycle.run(args.seconds, progress=lambda done, total: bar.update(round(done * 10),
                                                                                     round(total * 10)),
                                 isolate=args.isolate, shared=args.shared)
    print(json.dumps(result) if args.json else bench_cycle.text(result))
    return 0 if result["ok"] else 1


def run(args) -> int:
    if args.bench == "video":
        from teleop.rt.commands import bench_video_command

        return bench_video_command.run(args)
    if args.bench == "hal":
        from teleop.rt.commands import bench_hal_command

        return bench_hal_command.run(args)
    if args.bench == "canbus":
        from teleop.rt.commands import bench_canbus_command

        return bench_canbus_command.run(args)
    if args.bench == "sim-hw":
        from teleop.rt.commands import bench_sim_hw_command

        return bench_sim_hw_command.run(args)
    if args.bench == "trackers":
        from teleop.rt.commands import bench_trackers_command

        return bench_trackers_command.run(args)
    if args.bench == "camera-head":
        from teleop.rt.commands import bench_camera_head_command

        return bench_camera_head_command.run(args)
    if args.bench == "sim":
        return run_sim(args)
    if args.bench == "link":
        from teleop.rt.commands import bench_link_options

        return bench_link_options.run(args)
    if args.bench == "loop":
        from teleop.rt import bench_loop

        return bench_loop.main(args)
    if args.bench == "recorder":
        return run_recorder(args)
    if args.bench == "soak":
        from teleop.rt import bench_soak

        return bench_soak.main(args)
    if args.bench == "cycle":
        return run_cycle(args)
    from teleop.rt import bench_control

    result = bench_control.run(load_master_config(args.master), load_slave_config(args.slave), args.steps,
                                 realtime=not args.no_rt)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"control step over {result['steps']} steps at realistic states (budget p50 <= "
          f"{result['budget_p50_us']:.0f} us, p99 <= {result['budget_p99_us']:.0f} us):")
    for side in ("master", "slave"):
        print(f"  {side:6s}  p50 {result[f'{side}_step_us_p50']:7.1f} us   p99 {result[f'{side}_step_us_p99']:7.1f} us"
              f"   max {result[f'{side}_step_us_max']:7.1f} us   Pinocchio floor {result[f'{side}_pinocchio_floor_us']:5.1f} us")
    print(f"  fixed work  p50 {result['platform_fixed_work_us_p50']:7.1f} us   p99 "
          f"{result['platform_fixed_work_us_p99']:7.1f} us   (the machine's own tail on constant work)")
    print(f"  passivity layer (in the steps above; its worst case alone, budget p50 <= "
          f"{result['passivity_budget_us']:.0f} us): master p50 {result['master_passivity_us_p50']:.1f} us, p99 "
          f"{result['master_passivity_us_p99']:.1f} us; slave p50 {result['slave_passivity_us_p50']:.1f} us, p99 "
          f"{result['slave_passivity_us_p99']:.1f} us")
    rt = result["realtime"]
    print(f"  scheduling: SCHED_FIFO {rt['fifo_priority']}, memory locked {rt['memory_locked']}, CPUs {rt['cpus']}"
          if rt["fifo_priority"] else "  scheduling: normal (no SCHED_FIFO)")
    for warning in rt["warnings"]:
        print(f"  warning: {warning}")
    print("  within budget" if result["within_budget"] else "  OVER BUDGET")
    return 0


def run_sim(args) -> int:
    """Each scenario's first `--seconds`, no recording: wall time per simulated cycle and the real-time factor."""
    import math
    import statistics
    import time

    from teleop.errors import ConfigError
    from teleop.rt.config import read_toml
    from teleop.schema import build
    from teleop.rt.lockstep import LockstepSimulation, cycles_for
    from teleop.sim_hw.scenarios import SCENARIOS
    from teleop.sim_hw.sim_config import SimConfig

    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise ConfigError(f"--seconds = {args.seconds!r}: allowed a finite number > 0")
    master, slave = load_master_config(args.master), load_slave_config(args.slave)
    sim = build(SimConfig, read_toml(args.sim), str(args.sim))
    result = {"seconds_per_scenario": args.seconds, "substeps": sim.substeps, "repeat": args.repeat, "scenarios": {}}
    from teleop.rt.bench_control import platform_jitter
    from teleop.rt.lockstep_parallel import run_parallel

    for name, scenario in sorted(SCENARIOS.items()):
        entry = {}
        fixed_work = []  # the machine's speed at the time: a constant workload timed before each run
        for processes in (1, 2):
            walls = []
            for _ in range(args.repeat):  # this machine's speed varies between runs: the median and the best
                fixed_work.append(platform_jitter(500).p50_us)
                simulation = LockstepSimulation(master, slave, sim, scenario)
                n = cycles_for(args.seconds, simulation.period_s)
                t0 = time.perf_counter()
                try:
                    if processes == 1:
                        simulation.run(n)
                    else:
                        run_parallel(simulation, n)
                finally:
                    simulation.close()  # the HAL's sockets and buses when sim.hardware is not "plant"
                walls.append(time.perf_counter() - t0)
            wall, best = statistics.median(walls), min(walls)
            sim_s = n * simulation.period_s
            entry[f"{processes}p"] = {"cycles": n, "wall_time_s": round(wall, 3),
                                      "us_per_cycle": round(wall / n * 1e6, 1),
                                      "realtime_factor": round(sim_s / wall, 3),
                                      "realtime_factor_best": round(sim_s / best, 3),
                                      "wall_times_s": [round(w, 3) for w in walls]}
        entry["platform_fixed_work_us_p50"] = round(statistics.median(fixed_work), 1)
        result["scenarios"][name] = entry
    for p in ("1p", "2p"):
        result[f"realtime_factor_min_{p}"] = min(v[p]["realtime_factor"] for v in result["scenarios"].values())
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"lockstep simulation, {args.seconds:g} s of each scenario, {sim.substeps} plant sub-steps per cycle, "
          f"recording every cycle in memory; median (best) of {args.repeat} runs:")
    for name, v in result["scenarios"].items():
        one, two = v["1p"], v["2p"]
        print(f"  {name:12s} one process {one['us_per_cycle']:7.1f} us/cycle ({one['realtime_factor']:5.2f}x, "
              f"{one['realtime_factor_best']:5.2f}x)   two processes {two['us_per_cycle']:7.1f} us/cycle "
              f"({two['realtime_factor']:5.2f}x, {two['realtime_factor_best']:5.2f}x real time)   "
              f"fixed work {v['platform_fixed_work_us_p50']:5.1f} us")
    print("  (fixed work: a constant workload timed before each run, as in `teleop bench control`; a larger value "
          "means this machine was slower then)")
    return 0
