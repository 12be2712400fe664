"""`teleop analyze`: the 1-DoF linear analysis of Sec. 4 for the shipped (or given) configs.

Stable range of environment stiffness, displayed vs. real stiffness, and a PNG of both. Human-readable by
default, one JSON object with --json. The gains are the configs' (one axis); human, environment and link
come from the flags, defaults those of Scenario1DoF.

JSON: `stable` (the loop is stable in free space, so the stable range [0, k_env_max] is not empty),
`k_env_max_n_per_m` (null if unstable in free space or stable over the whole sweep), `stable_set_is_interval`,
`stable_intervals_n_per_m` ([start, end or null]), `spectral_radius_at_zero_k_env`,
`displayed_stiffness_limit_n_per_m` (K_s: what an infinitely stiff wall is displayed as), `rows` (one per
--k-env: k_env, k_displayed, k_displayed_analytic [N/m], spectral_radius, stable), `gains`, `scenario`, `plot`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from teleop.controllers.teleoperation_1dof import (
    DeviceGains1DoF,
    Scenario1DoF,
    build_system,
    with_env_stiffness,
)
from teleop.controllers.teleoperation_1dof_analysis import (
    displayed_impedance,
    spectral_radius,
    stable_env_stiffness_range,
    stiffness_table,
)
from teleop.errors import ConfigError
from teleop.rt.cli import EXIT_USAGE
from teleop.rt.config import DEFAULT_MASTER_CONFIG, DEFAULT_SLAVE_CONFIG, load_master_config, load_slave_config
from teleop.schema import field_bounds_text

AXES = {"x": 0, "y": 1, "z": 2}
# the paper's materials (Sec. 5, DESIGN.md §9) among a few others, for the table and the plot
MATERIALS = {500.0: "sponge", 5.0e4: "aluminium"}
DEFAULT_K_ENV = (100.0, 500.0, 2000.0, 1.0e4, 5.0e4, 1.0e5)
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


def _k_env(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: stiffness [N/m] must be a finite number >= 0")
    return value


def _delay_ms(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not allowed: the one-way delay [ms] must be > 0, a whole number of control periods "
            "(at least one: two loops on two PCs cannot exchange a value within the sample it is made in)"
        )
    return value


def register(sub) -> None:
    p = sub.add_parser("analyze", help="1-DoF stability and displayed-stiffness analysis (Sec. 4, Fig. 8)",
                       description=__doc__.splitlines()[0])
    p.add_argument("--master", type=Path, default=DEFAULT_MASTER_CONFIG, help=f"master config (default: {DEFAULT_MASTER_CONFIG})")
    p.add_argument("--slave", type=Path, default=DEFAULT_SLAVE_CONFIG, help=f"slave config (default: {DEFAULT_SLAVE_CONFIG})")
    p.add_argument("--axis", choices=sorted(AXES), default="x", help="Cartesian axis of the gains (default x)")
    p.add_argument("--delay-ms", type=_delay_ms, default=None,
                   help="one-way link delay each direction [ms], a whole number of control periods >= 1 "
                        f"(default {Scenario1DoF().delay_master_to_slave_samples} period)")
    defaults = Scenario1DoF()
    for flag, field in SCENARIO_FLAGS.items():
        p.add_argument(flag, type=_scenario_number(field), default=getattr(defaults, field),
                       help=f"{field} ({field_bounds_text(Scenario1DoF, field)}; default {getattr(defaults, field):g})")
    p.add_argument("--k-env", type=_k_env, nargs="+", default=list(DEFAULT_K_ENV), metavar="N_PER_M",
                   help="environment stiffnesses of the table [N/m] (default: "
                        + ", ".join(f"{k:g}" for k in DEFAULT_K_ENV) + ")")
    p.add_argument("--out", type=Path, default=Path("runs/analysis.png"), help="PNG to write (default: runs/analysis.png)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary (default: the summary)")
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
    master = load_master_config(args.master)
    slave = load_slave_config(args.slave)
    gains = DeviceGains1DoF.from_configs(master, slave, axis=AXES[args.axis])
    delay = _delay_samples(args.delay_ms, gains.period_s)
    if delay is None:
        return EXIT_USAGE
    scenario = Scenario1DoF(
        **{field: getattr(args, _attr(flag)) for flag, field in SCENARIO_FLAGS.items()},
        delay_master_to_slave_samples=delay,
        delay_slave_to_master_samples=delay,
    )
    stable_range = stable_env_stiffness_range(gains, scenario, *SWEEP_N_PER_M)
    rows = stiffness_table(gains, scenario, args.k_env)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_plot(args.out, gains, scenario, stable_range)
    summary = _summary(args, gains, scenario, stable_range, rows)
    if args.json:
        print(json.dumps(summary))
    else:
        _print_human(summary, gains, scenario)
    return 0


def _summary(args, gains, scenario, stable_range, rows) -> dict:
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
        "displayed_stiffness_limit_n_per_m": gains.slave_stiffness_n_per_m,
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
        "plot": str(args.out),
    }


def _print_human(s: dict, gains: DeviceGains1DoF, scenario: Scenario1DoF) -> None:
    d = scenario.delay_master_to_slave_samples
    print(f"1-DoF analysis (Sec. 4, Fig. 8), axis {s['axis']}, T = {gains.period_s * 1e3:g} ms, "
          f"link delay {d} + {d} samples")
    print(f"  master admittance M = {gains.master_mass_kg:g} kg, D = {gains.master_damping_n_s_per_m:g} N s/m;"
          f" slave impedance M = {gains.slave_mass_kg:g} kg, D = {gains.slave_damping_n_s_per_m:g} N s/m,"
          f" K = {gains.slave_stiffness_n_per_m:g} N/m")
    print(f"  human m = {scenario.human_mass_kg:g} kg, d = {scenario.human_damping_n_s_per_m:g} N s/m,"
          f" k = {scenario.human_stiffness_n_per_m:g} N/m; environment damping {scenario.env_damping_n_s_per_m:g}"
          " N s/m")
    if not s["stable"]:
        print(f"UNSTABLE in free space (spectral radius {s['spectral_radius_at_zero_k_env']:.6f} at k_e = 0)")
        if scenario.human_mass_kg >= gains.master_mass_kg:
            print(f"  the hand's mass {scenario.human_mass_kg:g} kg is not below the master's virtual mass "
                  f"{gains.master_mass_kg:g} kg: an admittance display needs M_m > m_h")
    elif s["k_env_max_n_per_m"] is None:
        print(f"stable for every k_e up to {SWEEP_N_PER_M[1]:.0e} N/m")
    else:
        print(f"stable for 0 <= k_e <= {s['k_env_max_n_per_m']:.4g} N/m "
              f"(spectral radius {s['spectral_radius_at_zero_k_env']:.6f} at k_e = 0)")
    if not s["stable_set_is_interval"]:
        others = ", ".join(_interval_text(iv) for iv in s["stable_intervals_n_per_m"][1 if s["stable"] else 0:])
        print(f"  the stable set is not an interval: also stable on {others}")
    print(f"displayed stiffness saturates at the slave's K = {s['displayed_stiffness_limit_n_per_m']:g} N/m")
    print(f"  {'k_e [N/m]':>10}  {'':10} {'displayed [N/m]':>16} {'k_e K/(k_e+K)':>14} {'spectral radius':>16}")
    for r in s["rows"]:
        note = "" if r["stable"] else "  unstable"
        print(f"  {r['k_env_n_per_m']:10.4g}  {r['material'] or '':10} {r['k_displayed_n_per_m']:16.5g}"
              f" {r['k_displayed_analytic_n_per_m']:14.5g} {r['spectral_radius']:16.6f}{note}")
    print(f"plot: {s['plot']}")


def _interval_text(iv) -> str:
    lo, hi = iv
    return f"[{lo:.4g}, {hi:.4g}] N/m" if hi is not None else f"[{lo:.4g}, {SWEEP_N_PER_M[1]:.0e}] N/m and beyond"


def write_plot(path: Path, gains: DeviceGains1DoF, scenario: Scenario1DoF, stable_range) -> None:
    """PNG: spectral radius vs k_e, displayed vs real stiffness, displayed impedance over frequency."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    k_grid = stable_range.k_grid_n_per_m[1:]  # log axes: k_e = 0 is reported in the text
    rho = stable_range.spectral_radius[1:]
    k_s = gains.slave_stiffness_n_per_m
    fig = Figure(figsize=(13, 9), layout="constrained")
    grid = fig.add_gridspec(2, 2)
    ax_rho, ax_k, ax_z = fig.add_subplot(grid[0, :]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])
    d = scenario.delay_master_to_slave_samples
    fig.suptitle(f"1-DoF teleoperation loop (Fig. 8): M_m = {gains.master_mass_kg:g} kg, "
                 f"D_m = {gains.master_damping_n_s_per_m:g} N s/m | M_s = {gains.slave_mass_kg:g} kg, "
                 f"D_s = {gains.slave_damping_n_s_per_m:g} N s/m, K_s = {k_s:g} N/m | "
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
                label="series k_e K_s / (k_e + K_s)")
    if ok.any():
        ax_k.loglog(k_table[ok], shown[ok], "o", color="tab:blue", ms=4, label="discrete model, stable")
    if (~ok).any():
        ax_k.loglog(k_table[~ok], shown[~ok], "x", color="tab:red", ms=5, label="discrete model, unstable")
    ax_k.axhline(k_s, color="gray", lw=0.8, ls=":")
    ax_k.annotate(f"K_s = {k_s:g} N/m", (k_table[0], k_s), xytext=(4, 4), textcoords="offset points", color="gray")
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
