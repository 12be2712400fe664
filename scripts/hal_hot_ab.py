"""One side's robot hardware read + write, warm and back to back in one process, against the same code of a git
revision: A/B of a change to the HAL's hot path with the machine's load hitting both alike.

Two rigs of the HIL suite (tests/hil_rigs.py: the simulated devices and the plant in this process, on a virtual
clock; the I/O board over loopback UDP, CAN on `teleop_ipc` or python-can's `virtual`), one built with the
working tree's classes, one with the classes of --module's files at --base (each file loaded as a module of its
own, its classes swapped in while the rig is built and brought up, so that the buses and sockets configure()
opens are of the base's classes too; module-level functions called through the working tree's modules stay
the working tree's). Rounds alternate between the two; per round the median of read + write, per rig the best
and the median of the rounds. --late-every N: every N-th command is answered a cycle late, so the
next read finds nothing new; those reads and the ones after them are reported apart. Only read() and write()
are timed (the devices step between them, untimed). Run from the clone's root:

    .venv/bin/python scripts/hal_hot_ab.py --base d3bd74c --side slave [--backend io_board] [--late-every 3]
"""

import argparse
import importlib
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import hil_rigs  # noqa: E402
from hil_rigs import P, bring_up  # noqa: E402

HAL_MODULES = ("teleop.drivers.robot_hardware", "teleop.drivers.io_board_transport", "teleop.drivers.io_board_codec",
               "teleop.drivers.can_transport", "teleop.drivers.cia402_drive", "teleop.drivers.jr3_can_bridge",
               "teleop.drivers.can_ipc_bus")


def old_classes(base: str, module: str, folder: Path) -> list[tuple[type, type]]:
    """(working tree's class, base's class) for every class `module` defines at `base`."""
    path = folder / (module.replace(".", "_") + ".py")
    path.write_text(subprocess.run(["git", "-C", str(ROOT), "show", f"{base}:{module.replace('.', '/')}.py"],
                                   check=True, capture_output=True, text=True).stdout)
    new = importlib.import_module(module)
    spec = importlib.util.spec_from_file_location(f"{module}_at_base", path)
    old = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = old
    spec.loader.exec_module(old)
    return [(getattr(new, k), v) for k, v in vars(old).items()
            if isinstance(v, type) and v.__module__ == spec.name and isinstance(getattr(new, k, None), type)]


def built_with(pairs, build):
    """build() with each working-tree class in `pairs` replaced by the base's in every teleop module (the base's
    and the rigs' included), restored afterwards."""
    saved = []
    for m in list(sys.modules.values()):
        name = getattr(m, "__name__", "")
        if not (name.startswith("teleop") or name == "hil_rigs"):  # the base's modules too: they import each other
            continue
        for key, value in list(vars(m).items()):
            for new, old in pairs:
                if value is new:
                    saved.append((m, key, value))
                    setattr(m, key, old)
    try:
        return build()
    finally:
        for m, key, value in saved:
            setattr(m, key, value)


class Timed:
    """A rig brought up, and its cycles timed round by round."""

    def __init__(self, rig, late_every: int):
        self.rig, self.late_every = rig, late_every
        q = bring_up(rig)
        self.tau = rig.model.gravity_torque(q)  # held, not computed per cycle
        self.k = rig.k0
        self.rng = np.random.default_rng(0)
        self.rounds, self.empty, self.after_empty = [], [], []

    def round(self, cycles: int) -> None:
        rig, hw, n = self.rig, self.rig.hardware, self.late_every
        us, kind = [], []
        for _ in range(cycles):
            k = self.k
            t = rig.clock(k) + int(self.rng.integers(0, 50_000))  # a node's wake-up: its deadline plus lateness
            empty = n and (k - 1) % n == 0  # the previous command was not answered in time
            if not empty:
                rig.begin_cycle(t)
            a = time.perf_counter_ns()
            hw.read(t, P)
            hw.write(t, P, self.tau)
            us.append((time.perf_counter_ns() - a) / 1e3)
            if not (n and k % n == 0):
                rig.end_cycle(t)
            kind.append(1 if empty else 2 if n and (k - 2) % n == 0 else 0)
            self.k += 1
        us, kind = np.array(us), np.array(kind)
        self.rounds.append(float(np.median(us[kind == 0])))
        if n:
            self.empty.append(float(np.median(us[kind == 1])))
            self.after_empty.append(float(np.median(us[kind == 2])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD", help="the git revision to compare with (default HEAD)")
    ap.add_argument("--module", action="append", choices=HAL_MODULES,
                    help="a module whose classes are taken from --base (repeatable; default all of them)")
    ap.add_argument("--backend", default="io_board", choices=("io_board", "teleop_ipc", "virtual"),
                    help="the devices' transport (default io_board)")
    ap.add_argument("--side", default="slave", choices=("slave", "master"), help="the side (default slave)")
    ap.add_argument("--rounds", type=int, default=9, help="alternating rounds per rig (default 9)")
    ap.add_argument("--cycles", type=int, default=1000, help="cycles per round (default 1000)")
    ap.add_argument("--late-every", type=int, default=0,
                    help="every N-th command answered a cycle late (default 0: never)")
    args = ap.parse_args()

    def build():
        if args.backend == "io_board":
            return hil_rigs.LockstepBoardRig(args.side)
        return hil_rigs.LockstepCanRig(args.side, interface=args.backend)

    with tempfile.TemporaryDirectory() as folder:
        pairs = [p for m in (args.module or HAL_MODULES) for p in old_classes(args.base, m, Path(folder))]
        # the base's rig brought up with its classes too: its buses and sockets are opened then (configure)
        rigs = {"base": built_with(pairs, lambda: Timed(build(), args.late_every)),
                "working tree": Timed(build(), args.late_every)}
    try:
        for r in range(args.rounds):
            for key in (("base", "working tree") if r % 2 == 0 else ("working tree", "base")):
                rigs[key].round(args.cycles)
        for key, timed in rigs.items():
            line = (f"{args.backend} {args.side}, {key} ({args.base if key == 'base' else 'now'}): read + write p50 "
                    f"best {min(timed.rounds):.1f} us, median {np.median(timed.rounds):.1f} us")
            if args.late_every:
                line += (f"; the read that finds nothing new {min(timed.empty):.1f} / {np.median(timed.empty):.1f} "
                         f"us, the one after it {min(timed.after_empty):.1f} / {np.median(timed.after_empty):.1f} us")
            print(line + f" (hardware {timed.rig.hardware.state.value})")
    finally:
        for timed in rigs.values():
            timed.rig.close()


if __name__ == "__main__":
    main()
