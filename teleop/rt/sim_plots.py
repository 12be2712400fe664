"""PNG plots of a lockstep run in the style of the paper's Figs. 11-14, contact phases shaded.

(a) position tracking: the master's command mapped into the slave frame by the clutch vs the slave's tool;
(b) force and (c) torque tracking: the operator's wrench at the master JR3, rotated into the slave frame, vs
the slave JR3's wrench (tool on environment); (d) screw turns over time for a screwing run.
Force and torque at the master are the hand's on the handle, at the slave the tool's on the environment: with
good force tracking the two curves coincide, as in Figs. 12 and 14.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from teleop.sim_hw.cycle_record import PHASE_CONTACT, CycleRecord

AXES = ("x", "y", "z")
_MASTER_COLOR, _SLAVE_COLOR, _CONTACT_COLOR = "tab:blue", "tab:red", "tab:orange"


def master_wrench_in_slave_frame(wrench_master: np.ndarray, R_slave_master: np.ndarray) -> np.ndarray:
    """Wrenches (n, 6) [N, N m] in the master base rotated into the slave base by R_slave_master (3, 3)."""
    R = np.asarray(R_slave_master, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
        raise ValueError(f"R_slave_master must be a finite (3, 3) rotation matrix, got {R!r}")
    w = np.asarray(wrench_master, dtype=float)
    return np.hstack((w[:, :3] @ R.T, w[:, 3:] @ R.T))


def _title(rec: CycleRecord, what: str) -> str:
    md = rec.metadata
    parts = [f"{k} {md[k]}" for k in ("scenario", "seed") if k in md]
    return what + (f" ({', '.join(parts)})" if parts else "")


def _figure(rec: CycleRecord, rows: int, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if rec.n_cycles < 2:
        raise ValueError(f"a plot needs at least 2 cycles, the record has {rec.n_cycles}")
    fig = Figure(figsize=(12, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def _shade_contact(ax, rec: CycleRecord, label: bool) -> None:
    """Contact phases as one shaded collection (cheap however often contact starts and stops)."""
    contact = rec.phase == PHASE_CONTACT
    if contact.any():
        ax.fill_between(rec.t_s, 0, 1, where=contact, step="post", transform=ax.get_xaxis_transform(),
                        color=_CONTACT_COLOR, alpha=0.18, lw=0, label="contact phase" if label else None)


def _finish(fig, axes, rec: CycleRecord, path: Path) -> Path:
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.set_xlim(float(rec.t_s[0]), float(rec.t_s[-1]))
    ncols = len(axes[0].get_legend_handles_labels()[1])
    axes[0].legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=ncols, fontsize=10, frameon=False)
    axes[-1].set_xlabel("time t [s]")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def plot_position_tracking(rec: CycleRecord, out_dir: Path | str, *, prefix: str = "") -> Path:
    """Fig. 11/13 style: master command (slave frame) vs slave tool position per axis, and the error norm."""
    fig, axes = _figure(rec, 4, 10.5)
    fig.suptitle(_title(rec, "Position tracking in the slave frame"), fontsize=13)
    for i, (ax, name) in enumerate(zip(axes, AXES)):
        _shade_contact(ax, rec, i == 0)
        ax.plot(rec.t_s, rec.slave_p_desired_m[:, i], color=_MASTER_COLOR, lw=1.6, label="master command")
        ax.plot(rec.t_s, rec.slave_p_tool_m[:, i], color=_SLAVE_COLOR, lw=1.2, ls="--", label="slave tool")
        ax.plot(rec.t_s, rec.slave_p_compliant_m[:, i], color="0.35", lw=0.9, ls=":",
                label="slave compliant pose")
        ax.set_ylabel(f"{name} [m]")
    error_mm = 1e3 * np.linalg.norm(rec.slave_p_desired_m - rec.slave_p_tool_m, axis=1)
    _shade_contact(axes[3], rec, False)
    axes[3].plot(rec.t_s, error_mm, color="k", lw=1.0)
    axes[3].set_ylabel("|command - tool| [mm]")
    return _finish(fig, axes, rec, Path(out_dir) / f"{prefix}position_tracking.png")


def _plot_wrench(rec: CycleRecord, out_dir, R_slave_master, first: int, quantity: str, unit: str, symbol: str,
                 name: str, prefix: str) -> Path:
    master = master_wrench_in_slave_frame(rec.master_wrench_operator, R_slave_master)
    fig, axes = _figure(rec, 3, 8.5)
    fig.suptitle(_title(rec, f"{quantity} tracking in the slave frame"), fontsize=13)
    for i, (ax, axis) in enumerate(zip(axes, AXES)):
        _shade_contact(ax, rec, i == 0)
        ax.plot(rec.t_s, master[:, first + i], color=_MASTER_COLOR, lw=1.6, label="master: operator (JR3)")
        ax.plot(rec.t_s, rec.slave_wrench_measured[:, first + i], color=_SLAVE_COLOR, lw=1.2, ls="--",
                label="slave: tool on environment (JR3)")
        ax.set_ylabel(f"{symbol}_{axis} [{unit}]")
    return _finish(fig, axes, rec, Path(out_dir) / f"{prefix}{name}.png")


def plot_force_tracking(rec: CycleRecord, out_dir: Path | str, R_slave_master: np.ndarray, *,
                        prefix: str = "") -> Path:
    """Fig. 12/14 style: operator force (master JR3, rotated into the slave frame) vs slave measured force."""
    return _plot_wrench(rec, out_dir, R_slave_master, 0, "Force", "N", "f", "force_tracking", prefix)


def plot_torque_tracking(rec: CycleRecord, out_dir: Path | str, R_slave_master: np.ndarray, *,
                         prefix: str = "") -> Path:
    """As plot_force_tracking for the torques [N m]."""
    return _plot_wrench(rec, out_dir, R_slave_master, 3, "Torque", "N m", "m", "torque_tracking", prefix)


def plot_screw_turns(rec: CycleRecord, out_dir: Path | str, *, prefix: str = "") -> Path:
    """Screw rotation into the hole [turns] over time, contact phases shaded."""
    fig, axes = _figure(rec, 1, 4.0)
    fig.suptitle(_title(rec, "Screw driven into the threaded hole"), fontsize=13)
    _shade_contact(axes[0], rec, True)
    axes[0].plot(rec.t_s, rec.env_screw_turns, color="tab:green", lw=1.6, label="screw turns")
    axes[0].set_ylabel("screw rotation [turns]")
    return _finish(fig, axes, rec, Path(out_dir) / f"{prefix}screw_turns.png")


def plot_run(rec: CycleRecord, out_dir: Path | str, R_slave_master: np.ndarray, *, screw: bool | None = None,
             prefix: str = "") -> list[Path]:
    """All plots of a run; the screw plot when `screw`, or (None) when the record shows any screw rotation."""
    paths = [plot_position_tracking(rec, out_dir, prefix=prefix),
             plot_force_tracking(rec, out_dir, R_slave_master, prefix=prefix),
             plot_torque_tracking(rec, out_dir, R_slave_master, prefix=prefix)]
    turns = rec.env_screw_turns
    if screw or (screw is None and bool(np.any(np.isfinite(turns) & (turns != 0.0)))):
        paths.append(plot_screw_turns(rec, out_dir, prefix=prefix))
    return paths
