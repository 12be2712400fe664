"""`teleop demo`: the most end-to-end job there is, run from a fresh clone by `make demo`.

It runs, in order and saying so: the config check of both sides (configs, URDFs, Pinocchio models), the
Sec. 4 stability analysis for the configured gains (summary and plot), the control-step benchmark of both
sides' full pipelines, and the lockstep simulation of the paper's exploration experiment.
"""

from __future__ import annotations

from pathlib import Path

from teleop.rt import cli

from teleop.rt.config import DEFAULT_MASTER_CONFIG

CONFIG_DIR = DEFAULT_MASTER_CONFIG.parent


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the end-to-end demo (config check, analysis, benchmark, simulation)")
    p.add_argument("--config-dir", type=Path, default=CONFIG_DIR, help=f"folder with master.toml and slave.toml (default: {CONFIG_DIR})")
    p.add_argument("--out", type=Path, default=Path("runs"), help="folder for the plots (default: runs)")
    p.set_defaults(func=run)


def run(args) -> int:
    master, slave = args.config_dir / "master.toml", args.config_dir / "slave.toml"
    jobs = [
        ("config check of the master", ["config", "check", "master", str(master)]),
        ("config check of the slave", ["config", "check", "slave", str(slave)]),
        ("Sec. 4 stability analysis", ["analyze", "--master", str(master), "--slave", str(slave),
                                       "--sim", str(args.config_dir / "sim.toml"),
                                       "--out", str(args.out / "analysis.png")]),
        ("control-step benchmark", ["bench", "control", "--master", str(master), "--slave", str(slave)]),
        ("the paper's exploration experiment, simulated", ["sim", "exploration", "--master", str(master),
                                                            "--slave", str(slave), "--sim", str(args.config_dir / "sim.toml"),
                                                            "--out", str(args.out / "exploration")]),
    ]
    for i, (title, argv) in enumerate(jobs, 1):
        print(f"\n== demo {i}/{len(jobs)}: {title}: teleop {' '.join(argv)}", flush=True)
        code = cli.main(argv)
        if code != 0:
            print(f"demo: step {i} ({title}) failed with exit code {code}")
            return code
    print(f"\ndemo: done: checked the configs, ran the analysis and the control benchmark, and simulated the "
          f"paper's exploration experiment (recording, plots and report in {args.out / 'exploration'}).")
    return 0
