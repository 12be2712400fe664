"""Stability and transparency of the sampled 1-DoF loop of Sec. 4 (Fig. 8): what the defaults are chosen by.

- stable iff the spectral radius of A is < 1;
- the stable range of environment stiffness k_e: a log sweep, every change of stability on the grid refined by
  bisection; the stable set need not be an interval (with a short round trip the loop's stability switches
  as the round-trip phase at the slave's contact resonance moves), so every stable interval found is kept;
- the displayed stiffness, the static ratio f_h / x_m the operator feels, against the series connection
  1 / (1/k_e + 1/K_k + 1/K_s) of environment, the slave's inner stiffness and its impedance that the
  continuous model predicts at DC (what an infinitely stiff wall is displayed as: K_k K_s / (K_k + K_s));
- the displayed impedance f_h / x_m over frequency [N/m, complex].

Pure functions of the gains and the scenario; no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teleop.controllers.teleoperation_1dof import (
    OUTPUT_NAMES,
    DeviceGains1DoF,
    LinearSystem,
    Scenario1DoF,
    build_system,
    with_env_stiffness,
)

_X_M = OUTPUT_NAMES.index("x_m_m")
_F_H = OUTPUT_NAMES.index("f_h_n")
_INTENT = 0  # the intent position: it enters through the human's grip only


def spectral_radius(system: LinearSystem) -> float:
    """max |eig(A)|; the loop is asymptotically stable iff this is < 1."""
    return float(np.max(np.abs(np.linalg.eigvals(system.A))))


def series_stiffness(*stiffnesses_n_per_m: float) -> float:
    """1 / sum(1 / k_i) [N/m]: springs in series (0 if any is 0; an infinite one drops out), the static display."""
    if any(k == 0 for k in stiffnesses_n_per_m):
        return 0.0
    return 1.0 / sum(1.0 / k for k in stiffnesses_n_per_m)


def displayed_stiffness_limit(gains: DeviceGains1DoF) -> float:
    """What an infinitely stiff wall is displayed as at DC [N/m]: the slave's inner and impedance springs in series."""
    return series_stiffness(gains.inner_stiffness_n_per_m, gains.slave_stiffness_n_per_m)


def displayed_impedance(system: LinearSystem, freqs_hz: np.ndarray, input_index: int = _INTENT) -> np.ndarray:
    """f_h / x_m [N/m] at z = exp(j 2 pi f T) for freqs_hz (N,); complex (N,).

    Both outputs are driven by the same input through the operator, so their ratio is the impedance of
    everything behind the handle, whichever operator input drives it. Meaningful where the loop is stable.
    """
    n = system.A.shape[0]
    b = system.B[:, input_index]
    out = np.empty(len(freqs_hz), dtype=complex)
    for i, f in enumerate(np.asarray(freqs_hz, dtype=float)):
        z = np.exp(2j * math.pi * f * system.period_s)
        g = np.linalg.solve(z * np.eye(n) - system.A, b)
        y = system.C @ g + system.D[:, input_index]
        out[i] = y[_F_H] / y[_X_M]
    return out


def displayed_stiffness(system: LinearSystem) -> float:
    """The static f_h / x_m [N/m] the operator feels (the DC value of `displayed_impedance`)."""
    return float(displayed_impedance(system, np.array([0.0]))[0].real)


def spectral_radius_sweep(gains: DeviceGains1DoF, scenario: Scenario1DoF, k_envs_n_per_m) -> np.ndarray:
    """Spectral radius of the loop against each environment stiffness in k_envs_n_per_m (N,); shape (N,)."""
    return np.array([spectral_radius(build_system(gains, with_env_stiffness(scenario, k))) for k in k_envs_n_per_m])


@dataclass(frozen=True)
class StableRange:
    """Stable environment stiffnesses of one setting, from a sweep over [0] + logspace(k_min, k_max).

    intervals: stable (start, end) pairs [N/m], ends refined by bisection to a relative 1e-10 and inclusive
    of the stable side; end None where the last sweep point is still stable. k_env_max_n_per_m: the end of
    the interval that starts at k_e = 0 (None when the loop is unstable in free space or stable over the
    whole sweep). k_grid_n_per_m and spectral_radius: the sweep itself, shape (N,) each.
    """

    intervals: tuple[tuple[float, float | None], ...]
    k_env_max_n_per_m: float | None
    stable_at_zero: bool
    is_interval: bool
    k_grid_n_per_m: np.ndarray
    spectral_radius: np.ndarray


def _refine(is_stable, stable_k: float, unstable_k: float, rel_tol: float = 1e-10) -> float:
    """The stable end of [stable_k, unstable_k] (either order) after bisection down to rel_tol."""
    while abs(unstable_k - stable_k) > rel_tol * max(abs(stable_k), abs(unstable_k)):
        lo, hi = sorted((stable_k, unstable_k))
        mid = 0.5 * (lo + hi) if lo == 0.0 else math.sqrt(lo * hi)  # geometric: the sweep is logarithmic
        if is_stable(mid):
            stable_k = mid
        else:
            unstable_k = mid
    return stable_k


def stable_env_stiffness_range(
    gains: DeviceGains1DoF,
    scenario: Scenario1DoF,
    k_min_n_per_m: float = 1.0,
    k_max_n_per_m: float = 1e9,
    points_per_decade: int = 40,
) -> StableRange:
    """Where in k_e in {0} u [k_min, k_max] [N/m] the loop is stable, for these gains and this scenario."""
    if not 0 < k_min_n_per_m < k_max_n_per_m or points_per_decade < 1:
        raise ValueError(
            f"need 0 < k_min < k_max and points_per_decade >= 1; got k_min={k_min_n_per_m}, "
            f"k_max={k_max_n_per_m}, points_per_decade={points_per_decade}"
        )
    decades = math.log10(k_max_n_per_m / k_min_n_per_m)
    grid = np.concatenate(([0.0], np.logspace(math.log10(k_min_n_per_m), math.log10(k_max_n_per_m),
                                              int(math.ceil(decades * points_per_decade)) + 1)))
    rho = spectral_radius_sweep(gains, scenario, grid)
    stable = rho < 1.0

    def is_stable(k: float) -> bool:
        return spectral_radius(build_system(gains, with_env_stiffness(scenario, k))) < 1.0

    intervals: list[tuple[float, float | None]] = []
    start = 0.0 if stable[0] else None
    for i in range(len(grid) - 1):
        if stable[i] and not stable[i + 1]:
            intervals.append((start, _refine(is_stable, grid[i], grid[i + 1])))
        elif not stable[i] and stable[i + 1]:
            start = _refine(is_stable, grid[i + 1], grid[i])
    if stable[-1]:
        intervals.append((start, None))
    k_max = intervals[0][1] if stable[0] else None
    grid.setflags(write=False)
    rho.setflags(write=False)
    return StableRange(
        intervals=tuple(intervals),
        k_env_max_n_per_m=k_max,
        stable_at_zero=bool(stable[0]),
        is_interval=len(intervals) <= 1,
        k_grid_n_per_m=grid,
        spectral_radius=rho,
    )


@dataclass(frozen=True)
class StiffnessRow:
    """Displayed against real stiffness at one environment; k_displayed is meaningful only where stable."""

    k_env_n_per_m: float
    k_displayed_n_per_m: float
    k_displayed_analytic_n_per_m: float
    spectral_radius: float
    stable: bool


def stiffness_table(gains: DeviceGains1DoF, scenario: Scenario1DoF, k_envs_n_per_m) -> tuple[StiffnessRow, ...]:
    """One StiffnessRow per environment stiffness [N/m] in k_envs_n_per_m."""
    rows = []
    for k in k_envs_n_per_m:
        system = build_system(gains, with_env_stiffness(scenario, k))
        rho = spectral_radius(system)
        rows.append(StiffnessRow(
            k_env_n_per_m=float(k),
            k_displayed_n_per_m=displayed_stiffness(system),
            k_displayed_analytic_n_per_m=series_stiffness(float(k), gains.inner_stiffness_n_per_m,
                                                          gains.slave_stiffness_n_per_m),
            spectral_radius=rho,
            stable=rho < 1.0,
        ))
    return tuple(rows)
