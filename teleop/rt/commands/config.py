"""`teleop config check|describe`: validate a config file, or list every key with its type and range."""

from __future__ import annotations

import json
from pathlib import Path

from teleop.controllers.master_params import MasterConfig
from teleop.controllers.models import master_model, slave_model
from teleop.controllers.slave_params import SlaveConfig
from teleop.rt.config import load_master_config, load_slave_config
from teleop.schema import describe

SIDES = {
    "master": (MasterConfig, load_master_config, master_model),
    "slave": (SlaveConfig, load_slave_config, slave_model),
}


def register(sub) -> None:
    p = sub.add_parser("config", help="check a config file or describe the keys of a side")
    verbs = p.add_subparsers(dest="verb", required=True)
    check = verbs.add_parser("check", help="load and validate a config (and its URDF); exit 2 if invalid")
    check.add_argument("side", choices=sorted(SIDES))
    check.add_argument("path", type=Path)
    check.add_argument("--json", action="store_true")
    desc = verbs.add_parser("describe", help="every key of a config (master, slave, sim, hardware) with its type "
                                             "and range")
    desc.add_argument("side", choices=sorted(SIDES) + ["sim", "hardware"])
    p.set_defaults(func=run)


def run(args) -> int:
    if args.verb == "describe":
        if args.side == "sim":
            from teleop.sim_hw.sim_config import SimConfig

            cls = SimConfig
        elif args.side == "hardware":
            from teleop.drivers.hardware_config import HardwareConfig

            cls = HardwareConfig
        else:
            cls = SIDES[args.side][0]
        for key, tp, text in describe(cls):
            if args.side == "hardware" and key.startswith("joints"):
                continue  # not keys of a hardware file: the loader takes them from robot_config
            print(f"{key:48s} {tp:10s} {text}")
        return 0
    _, loader, model_of = SIDES[args.side]
    cfg = loader(args.path)
    model = model_of(cfg)
    summary = {
        "side": args.side,
        "path": str(args.path),
        "urdf": cfg.robot.urdf,
        "joints": [j.name for j in cfg.robot.joints],
        "mass_kg": round(model.total_mass_kg, 3),
        "valid": True,
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{args.path}: valid {args.side} config, {len(summary['joints'])} joints, "
              f"model {Path(cfg.robot.urdf).name} ({summary['mass_kg']} kg)")
    return 0
