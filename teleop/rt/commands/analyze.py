"""`teleop analyze`: the 1-DoF linear analysis of Sec. 4 for the shipped (or given) configs.

Stable range of environment stiffness, displayed vs. real stiffness, and a PNG of both. Human-readable by
default, one JSON object with --json. The gains are the configs' (one axis); human, environment and link
come from the flags, defaults those of Scenario1DoF.

JSON: `stable` (the loop is stable in free space, so the stable range [0, k_env_max] is not empty),
`k_env_max_n_per_m` (null if unstable in free space or stable over the whole sweep), `stable_set_is_interval`,
`stable_intervals_n_per_m` ([start, end or null]), `spectral_radius_at_zero_k_env`,
`displayed_stiffness_limit_n_per_m` (K_k K_s / (K_k + K_s): what an infinitely stiff wall is displayed as),
`rows` (one per --k-env: k_env, k_displayed, k_displayed_analytic [N/m], spectral_radius, stable),
`displayed_stiffness` (one per --k-env: k_e, analysis_n_per_m, simulation_n_per_m: the same stiffness measured
by pressing the simulated slave into a wall, teleop/rt/wall_press.py; null with --no-simulation, for a
rotational axis, or where the analysis finds the loop unstable), `gains`, `scenario`, `plot`.
Axes x, y, z are translational; rx, ry, rz the rotational analogue (the rotational gains, the arm's inertia
about the axis; stiffnesses in N m/rad, the human flags' defaults those of a wrist).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from teleop.controllers.teleoperation_1dof import (
    AXIS_NAMES,
    DeviceGains1DoF,
    Scenario1DoF,
    build_system,
    with_env_stiffness,
)
from teleop.controllers.teleoperation_1dof_analysis import (
    displayed_impedance,
    displayed_stiffness_limit,
    spectral_radius,
    stable_env_stiffness_range,
    stiffness_table,
)
from teleop.errors import ConfigError
from teleop.rt.cli import EXIT_USAGE
from teleop.rt.commands.options import add_config_file_options, number_option
from teleop.rt.config import DEFAULT_SIM_CONFIG, load_master_config, load_slave_config
from teleop.schema import field_bounds_text

AXES = {name: i for i, name in enumerate(AXIS_NAMES)}
# the paper's materials (Sec. 5, DESIGN.md §9) among a few others, for the table and the plot
MATERIALS = {500.0: "sponge", 5.0e4: "aluminium"}
DEFAULT_K_ENV = (100.0, 500.0, 2000.0, 1.0e4, 5.0e4, 1.0e5)
DEFAULT_K_ENV_ROTATION = (1.0, 5.0, 20.0, 50.0, 200.0, 1000.0)  # N m/rad: up to the screw's socket and beyond
# a wrist on the handle for a rotational axis: sim_hw.operator.ArmImpedance's defaults; the screw's coupling damping
ROTATION_SCENARIO = {"human_mass_kg": 0.005, "human_damping_n_s_per_m": 0.2, "human_stiffness_n_per_m": 5.0,
                     "env_damping_n_s_per_m": 0.1}
SWEEP_N_PER_M = (1.0, 1.0e9)
# flag -> Scenario1DoF field it sets
SCENARIO_FLAGS = {
    "--human-mass": "human_mass_kg",
    "--human-damping": "human_damping_n_s_per_m",
    "--human-stiffness": "human_stiffness_n_per_m",
    "--env-damping": "env_damping_n_s_per_m",
}


def _scenario_number(field: str):
    """argparse type: a float that Scenario1DoF accepts for `field`, else a message with the allowed range."""

    def parse(text: str) -> float:
        try:
            value = float(text)
            Scenario1DoF(**{field: value})
        except (ValueError, ConfigError):
            raise argparse.ArgumentTypeError(
                f"{text!r} is not allowed: {field} must be a finite number {field_bounds_text(Scenario1DoF, field)}"
            ) from None
        return value

    return parse


_k_env = number_option("--k-env", 0.0, why=" [N/m, N m/rad for a rotational axis]")
_delay_ms = number_option("--delay-ms", 0.0, low_open=True,
                          why=" [ms], a whole number of control periods (at least one: two loops on two PCs cannot "
                              "exchange a value within the sample it is made in)")


def register(sub) -> None:
    p = sub.add_parser("analyze", help="1-DoF stability and displayed-stiffness analysis (Sec. 4, Fig. 8)",
                       description=__doc__.splitlines()[0])
    add_config_file_options(p, sim=None)
    p.add_argument("--axis", choices=list(AXES), default="x",
                   help="axis of the gains: x, y, z, or rotation about them rx, ry, rz (default x)")
    p.add_argument("--delay-ms", type=_delay_ms, default=None,
                   help="one-way link delay each direction [ms], a whole number of control periods >= 1 "
                        f"(default {Scenario1DoF().delay_master_to_slave_samples} period)")
    defaults = Scenario1DoF()
    for flag, field in SCENARIO_FLAGS.items():
        p.add_argument(flag, type=_scenario_number(field), default=None,
                       help=f"{field} ({field_bounds_text(Scenario1DoF, field)}; default {getattr(defaults, field):g}, "
                            f"{ROTATION_SCENARIO[field]:g} for a rotational axis)")
    p.add_argument("--k-env", type=_k_env, nargs="+", default=None, metavar="N_PER_M",
                   help="environment stiffnesses of the table [N/m, N m/rad for a rotational axis] (default: "
                        + ", ".join(f"{k:g}" for k in DEFAULT_K_ENV) + "; rotational "
                        + ", ".join(f"{k:g}" for k in DEFAULT_K_ENV_ROTATION) + ")")
    p.add_argument("--sim", type=Path, default=DEFAULT_SIM_CONFIG,
                   help=f"simulation config of the wall presses (default {DEFAULT_SIM_CONFIG})")
    p.add_argument("--no-simulation", action="store_true",
                   help="skip measuring the displayed stiffness in the simulation (default: measure it, "
                        "one wall press per --k-env on up to two processes, a few seconds)")
    p.add_argument("--out", type=Path, default=Path("runs/analysis.png"),
                   help="PNG to write (default runs/analysis.png)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of the summary (default: summary)")
    p.set_defaults(func=run)


def _delay_samples(delay_ms: float | None, period_s: float) -> int | None:
    """Whole samples of --delay-ms at period_s; None (after a message) if that is not an allowed delay."""
    if delay_ms is None:
        return Scenario1DoF().delay_master_to_slave_samples
    samples = delay_ms * 1e-3 / period_s
    rounded = round(samples)
    try:
        if abs(samples - rounded) > 1e-9 * max(1.0, samples):
            raise ConfigError("not a whole number of periods")
        Scenario1DoF(delay_master_to_slave_samples=rounded, delay_slave_to_master_samples=rounded)
    except ConfigError:
        allowed = field_bounds_text(Scenario1DoF, "delay_master_to_slave_samples")
        print(f"teleop analyze: error: argument --delay-ms: {delay_ms:g} is not allowed: must be a whole number "
              f"of control periods of {period_s * 1e3:g} ms, {allowed} periods", file=sys.stderr)
        return None
    return rounded


def _attr(flag: str) -> str:
    """argparse's attribute name of a --flag."""
    return flag.lstrip("-").replace("-", "_")


def run(args) -> int:
    from teleop.rt.output_paths import output_figure

    output_figure(args.out)  # before the simulation: a path that cannot be written is said at once
    master = load_master_config(args.master)
    slave = load_slave_config(args.slave)
    gains = DeviceGains1DoF.from_configs(master, slave, axis=AXES[args.axis])
    delay = _delay_samples(args.delay_ms, gains.period_s)
    if delay is None:
        return EXIT_USAGE
    rotational = AXES[args.axis] >= 3
    defaults = Scenario1DoF()
    scenario = Scenario1DoF(
        **{field: _given(getattr(args, _attr(flag)),
                         ROTATION_SCENARIO[field] if rotational else getattr(defaults, field))
           for flag, field in SCENARIO_FLAGS.items()},
        delay_master_to_slave_samples=delay,
        delay_slave_to_master_samples=delay,
    )
    if args.k_env is None:
        args.k_env = list(DEFAULT_K_ENV_ROTATION if rotational else DEFAULT_K_ENV)
    sim = None
    if not (args.no_simulation or rotational):
        from teleop.rt.config import read_toml
        from teleop.schema import build
        from teleop.sim_hw.sim_config import SimConfig

        if not args.sim.exists() and args.sim != DEFAULT_SIM_CONFIG:  # the default may be absent: built-in values
            raise ConfigError(f"--sim {args.sim}: no such file (give a simulation config, or --no-simulation)")
        sim = build(SimConfig, read_toml(args.sim) if args.sim.exists() else {}, str(args.sim))
    stable_range = stable_env_stiffness_range(gains, scenario, *SWEEP_N_PER_M)
    rows = stiffness_table(gains, scenario, args.k_env)
    measured = _simulate(args, master, slave, sim, scenario, rows) if sim is not None else {}
    write_plot(args.out, gains, scenario, stable_range, measured)
    summary = _summary(args, gains, scenario, stable_range, rows, measured)
    if args.json:
        print(json.dumps(summary))
    else:
        _print_human(summary, gains, scenario)
    return 0


def _given(value, default):
    return default if value is None else value


def _simulate(args, master, slave, sim, scenario, rows) -> dict[float, float]:
    """k_e -> the displayed stiffness measured by a wall press in the simulation, for each stable row."""
    import os

    from teleop.rt.wall_press import measure_displayed_stiffnesses

    stable = [r for r in rows if r.stable and r.k_env_n_per_m > 0]
    if not stable:
        return {}
    bar = None
    if not args.json:
        from teleop.rt.progress import ProgressBar

        bar = ProgressBar("wall presses in the simulation")
    processes = min(2, len(os.sched_getaffinity(0)))
    results = measure_displayed_stiffnesses(
        master, slave, sim, [r.k_env_n_per_m for r in stable], [r.k_displayed_n_per_m for r in stable],
        axis=AXES[args.axis], env_damping_n_s_per_m=scenario.env_damping_n_s_per_m, processes=processes,
        progress=bar.update if bar is not None else None)
    if bar is not None:
        bar.close()
    return {r.k_env_n_per_m: r.displayed_n_per_m for r in results}


def _summary(args, gains, scenario, stable_range, rows, measured) -> dict:
    return {
        "axis": args.axis,
        "master_config": str(args.master),
        "slave_config": str(args.slave),
        "period_s": gains.period_s,
        "gains": {k: getattr(gains, k) for k in gains.__dataclass_fields__},
        # k_e is swept, so the scenario's own value is left out
        "scenario": {k: getattr(scenario, k) for k in scenario.__dataclass_fields__ if k != "env_stiffness_n_per_m"},
        "stable": stable_range.stable_at_zero,
        "k_env_max_n_per_m": stable_range.k_env_max_n_per_m,
        "stable_set_is_interval": stable_range.is_interval,
        "stable_intervals_n_per_m": [list(iv) for iv in stable_range.intervals],
        "k_env_sweep_n_per_m": [0.0, SWEEP_N_PER_M[1]],
        "spectral_radius_at_zero_k_env": float(stable_range.spectral_radius[0]),
        "displayed_stiffness_limit_n_per_m": displayed_stiffness_limit(gains),
        "rows": [
            {
                "k_env_n_per_m": r.k_env_n_per_m,
                "material": MATERIALS.get(r.k_env_n_per_m),
                "k_displayed_n_per_m": r.k_displayed_n_per_m,
                "k_displayed_analytic_n_per_m": r.k_displayed_analytic_n_per_m,
                "spectral_radius": r.spectral_radius,
                "stable": r.stable,
            }
            for r in rows
        ],
        "displayed_stiffness": [
            {"k_e": r.k_env_n_per_m, "analysis_n_per_m": r.k_displayed_n_per_m if r.stable else None,
             "simulation_n_per_m": measured.get(r.k_env_n_per_m)}
            for r in rows
        ],
        "plot": str(args.out),
    }


def _units(axis: str) -> tuple[str, str, str]:
    """(mass, damping, stiffness) units of a translational or a rotational axis."""
    return ("kg m^2", "N m s/rad", "N m/rad") if AXES[axis] >= 3 else ("kg", "N s/m", "N/m")


def _print_human(s: dict, gains: DeviceGains1DoF, scenario: Scenario1DoF) -> None:
    d = scenario.delay_master_to_slave_samples
    m, c, k = _units(s["axis"])
    print(f"1-DoF analysis (Sec. 4, Fig. 8), axis {s['axis']}, T = {gains.period_s * 1e3:g} ms, "
          f"link delay {d} + {d} samples")
    print(f"  master admittance M = {gains.master_mass_kg:g} {m}, D = {gains.master_damping_n_s_per_m:g} {c};"
          f" slave impedance M = {gains.slave_mass_kg:g} {m}, D = {gains.slave_damping_n_s_per_m:g} {c},"
          f" K = {gains.slave_stiffness_n_per_m:g} {k}")
    print(f"  slave stiffness control K_k = {gains.inner_stiffness_n_per_m:g} {k}, D_k = "
          f"{gains.inner_damping_n_s_per_m:g} {c}, arm inertia along the axis {gains.arm_mass_kg:.4g} {m} "
          "(operational space, home pose)")
    print(f"  human m = {scenario.human_mass_kg:g} {m}, d = {scenario.human_damping_n_s_per_m:g} {c},"
          f" k = {scenario.human_stiffness_n_per_m:g} {k}; environment damping {scenario.env_damping_n_s_per_m:g} {c}")
    if not s["stable"]:
        print(f"UNSTABLE in free space (spectral radius {s['spectral_radius_at_zero_k_env']:.6f} at k_e = 0)")
        if scenario.human_mass_kg >= gains.master_mass_kg:
            print(f"  the hand's mass {scenario.human_mass_kg:g} {m} is not below the master's virtual mass "
                  f"{gains.master_mass_kg:g} {m}: an admittance display needs M_m > m_h")
    elif s["k_env_max_n_per_m"] is None:
        print(f"stable for every k_e up to {SWEEP_N_PER_M[1]:.0e} {k}")
    else:
        print(f"stable for 0 <= k_e <= {s['k_env_max_n_per_m']:.4g} {k} "
              f"(spectral radius {s['spectral_radius_at_zero_k_env']:.6f} at k_e = 0)")
    if not s["stable_set_is_interval"]:
        others = ", ".join(_interval_text(iv, k) for iv in s["stable_intervals_n_per_m"][1 if s["stable"] else 0:])
        print(f"  the stable set is not an interval: also stable on {others}")
    print(f"displayed stiffness saturates at K_k K_s / (K_k + K_s) = {s['displayed_stiffness_limit_n_per_m']:.5g} {k}")
    print(f"  {'k_e':>10}  {'':10} {'analysis':>10} {'series':>10} {'simulation':>11} {'sim/analysis':>13}"
          f" {'spectral radius':>16}   [{k}]")
    for r, shown in zip(s["rows"], s["displayed_stiffness"]):
        note = "" if r["stable"] else "  unstable"
        sim = shown["simulation_n_per_m"]
        sim_text = f"{sim:11.5g} {sim / r['k_displayed_n_per_m']:13.3f}" if sim is not None else f"{'-':>11} {'':13}"
        print(f"  {r['k_env_n_per_m']:10.4g}  {r['material'] or '':10} {r['k_displayed_n_per_m']:10.5g}"
              f" {r['k_displayed_analytic_n_per_m']:10.5g} {sim_text} {r['spectral_radius']:16.6f}{note}")
    print("  analysis: the sampled loop at DC; series: 1/(1/k_e + 1/K_k + 1/K_s); simulation: the slave pressed "
          "into a wall" if any(d["simulation_n_per_m"] is not None for d in s["displayed_stiffness"])
          else "  analysis: the sampled loop at DC; series: 1/(1/k_e + 1/K_k + 1/K_s)")
    print(f"plot: {s['plot']}")


def _interval_text(iv, unit: str) -> str:
    lo, hi = iv
    return f"[{lo:.4g}, {hi:.4g}] {unit}" if hi is not None else f"[{lo:.4g}, {SWEEP_N_PER_M[1]:.0e}] {unit} and beyond"


def write_plot(path: Path, gains: DeviceGains1DoF, scenario: Scenario1DoF, stable_range,
               measured: dict[float, float] | None = None) -> None:
    """PNG: spectral radius vs k_e, displayed vs real stiffness (with the simulation's wall presses, measured:
    k_e -> displayed), displayed impedance over frequency."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    k_grid = stable_range.k_grid_n_per_m[1:]  # log axes: k_e = 0 is reported in the text
    rho = stable_range.spectral_radius[1:]
    k_s = gains.slave_stiffness_n_per_m
    k_limit = displayed_stiffness_limit(gains)
    fig = Figure(figsize=(13, 9), layout="constrained")
    grid = fig.add_gridspec(2, 2)
    ax_rho, ax_k, ax_z = fig.add_subplot(grid[0, :]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])
    d = scenario.delay_master_to_slave_samples
    fig.suptitle(f"1-DoF teleoperation loop (Fig. 8): M_m = {gains.master_mass_kg:g} kg, "
                 f"D_m = {gains.master_damping_n_s_per_m:g} N s/m\n M_s = {gains.slave_mass_kg:g} kg, "
                 f"D_s = {gains.slave_damping_n_s_per_m:g} N s/m, K_s = {k_s:g} N/m, "
                 f"K_k = {gains.inner_stiffness_n_per_m:g} N/m, D_k = {gains.inner_damping_n_s_per_m:g} N s/m | "
                 f"T = {gains.period_s * 1e3:g} ms, delay {d}+{d} samples", fontsize=11)

    for i, (lo, hi) in enumerate(stable_range.intervals):
        ax_rho.axvspan(max(lo, k_grid[0]), hi if hi is not None else k_grid[-1], color="tab:green", alpha=0.15,
                       label="stable" if i == 0 else None)
    ax_rho.semilogx(k_grid, rho, color="tab:blue", lw=1.8, label="spectral radius of A")
    ax_rho.axhline(1.0, color="k", ls="--", lw=1.0, label="unit circle")
    if stable_range.k_env_max_n_per_m is not None:
        k_max = stable_range.k_env_max_n_per_m
        ax_rho.axvline(k_max, color="tab:red", lw=1.0)
        ax_rho.annotate(f"k_e,max = {k_max:.3g} N/m", (k_max, 1.0), xytext=(-8, 12), textcoords="offset points",
                        ha="right", color="tab:red")
    for k, name in MATERIALS.items():
        ax_rho.axvline(k, color="gray", lw=0.8, ls=":")
        ax_rho.annotate(name, (k, 0), xycoords=("data", "axes fraction"), xytext=(3, 4),
                        textcoords="offset points", color="gray")
    # zoom on the unit line: the margins that matter are a few per cent
    lowest = float(rho.min())
    zoom = max(abs(1.0 - lowest), 1e-3)
    ax_rho.set_ylim(min(lowest, 1.0) - 0.3 * zoom, max(1.0, min(float(rho.max()), 1.0 + 1.5 * zoom)) + 0.5 * zoom)
    if not stable_range.intervals:
        ax_rho.text(0.5, 0.5, "no stable k_e in the sweep", transform=ax_rho.transAxes, ha="center",
                    color="tab:red", fontsize=14)
    ax_rho.set_xlim(k_grid[0], k_grid[-1])
    ax_rho.set_xlabel("environment stiffness k_e [N/m]")
    ax_rho.set_ylabel("spectral radius max|eig(A)|")
    ax_rho.set_title("stability against environment stiffness (stable where < 1)")
    ax_rho.legend(loc="upper left")
    ax_rho.grid(True, which="both", alpha=0.3)

    k_table = np.logspace(0, math.log10(k_grid[-1]), 46)
    rows = stiffness_table(gains, scenario, k_table)
    shown = np.array([r.k_displayed_n_per_m for r in rows])
    ok = np.array([r.stable for r in rows])
    ax_k.loglog(k_table, k_table, color="k", ls="--", lw=1.0, label="identity (perfect transparency)")
    ax_k.loglog(k_table, [r.k_displayed_analytic_n_per_m for r in rows], color="tab:orange", lw=2.5,
                label="series 1 / (1/k_e + 1/K_k + 1/K_s)")
    if ok.any():
        ax_k.loglog(k_table[ok], shown[ok], "o", color="tab:blue", ms=4, label="discrete model, stable")
    if (~ok).any():
        ax_k.loglog(k_table[~ok], shown[~ok], "x", color="tab:red", ms=5, label="discrete model, unstable")
    if measured:
        ax_k.loglog(list(measured), list(measured.values()), "s", mfc="none", color="tab:green", ms=8,
                    label="simulation, slave pressed into a wall")
    ax_k.axhline(k_limit, color="gray", lw=0.8, ls=":")
    ax_k.annotate(f"K_k K_s / (K_k + K_s) = {k_limit:.4g}", (k_table[0], k_limit), xytext=(4, 4),
                  textcoords="offset points", color="gray")
    ax_k.set_xlabel("real environment stiffness k_e [N/m]")
    ax_k.set_ylabel("displayed stiffness f_h / x_m at DC [N/m]")
    ax_k.set_title("displayed vs real stiffness")
    ax_k.legend(loc="upper left", fontsize=9)
    ax_k.grid(True, which="both", alpha=0.3)

    freqs = np.logspace(-1, math.log10(0.2 / gains.period_s), 200)
    for (k, name), color in zip(MATERIALS.items(), ("tab:green", "tab:purple")):
        system = build_system(gains, with_env_stiffness(scenario, k))
        z = np.abs(displayed_impedance(system, freqs))
        unstable = spectral_radius(system) >= 1.0  # a frequency response of an unstable loop is not felt
        ax_z.loglog(freqs, z, color=color, lw=1.8, alpha=0.4 if unstable else 1.0,
                    label=f"displayed, {name} k_e = {k:g} N/m" + (" (loop UNSTABLE)" if unstable else ""))
        real = np.abs(k + 2j * math.pi * freqs * scenario.env_damping_n_s_per_m)
        ax_z.loglog(freqs, real, color=color, lw=1.0, ls="--", label=f"real k_e + j w d_e, {name}")
    ax_z.set_xlabel("frequency [Hz]")
    ax_z.set_ylabel("|f_h / x_m| [N/m]")
    ax_z.set_title("displayed impedance over frequency")
    ax_z.legend(loc="upper left", fontsize=9)
    ax_z.grid(True, which="both", alpha=0.3)
    fig.savefig(path, dpi=110)
