"""Stable or not, over the link's delay and the environment's stiffness, with and without the passivity layer.

Each cell of the map is one short lockstep run of the cone-touch scenario (one press on the cone's tip) with
the cone's stiffness k_e, the link's one-way network latency each direction, and config/sim.toml's
passivity.enabled off and on. A run is judged by the simulation's own contact-stability metric
(teleop/sim_hw/metrics.py) and its peak force:
  stable       the contact phase settles (the report's contact_stable)
  oscillating  bounded (peak force below DIVERGED_FACTOR times the operator's push) but not settled
  diverged     the force ran away (beyond that), or a side stopped the run (a fault: the arm was driven hard)
  no contact   no contact phase long enough to judge (the tool did not stay on the cone)
"""

from __future__ import annotations

from dataclasses import dataclass

STABLE, OSCILLATING, DIVERGED, NO_CONTACT = "stable", "oscillating", "diverged", "no contact"
VERDICTS = (STABLE, OSCILLATING, DIVERGED, NO_CONTACT)
DIVERGED_FACTOR = 3.0  # peak force beyond this many times the operator's push: the contact ran away


@dataclass(frozen=True)
class Cell:
    delay_ms: float
    stiffness_n_per_m: float
    passivity: bool


def verdict(report: dict, push_n: float) -> str:
    """The cell's class from a `teleop sim`-style report (contact_stable, peak_contact_force_n, failed)."""
    if report.get("failed") is not None:
        return DIVERGED
    peak = report.get("peak_contact_force_n")
    if peak is not None and peak > DIVERGED_FACTOR * push_n:
        return DIVERGED
    stable = report.get("contact_stable")
    if stable is None:
        return NO_CONTACT
    return STABLE if stable else OSCILLATING


def plot(rows: list[dict], delays_ms: list[float], stiffnesses: list[float], path) -> None:
    """Two panels (without, with the layer): a marker per cell, delay across, stiffness up (log)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    style = {STABLE: ("o", "tab:green"), OSCILLATING: ("s", "tab:orange"), DIVERGED: ("X", "tab:red"),
             NO_CONTACT: ("^", "tab:gray")}
    fig = Figure(figsize=(10, 4.2))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharey=True)
    for ax, on in zip(axes, (False, True)):
        for v in VERDICTS:
            pts = [(delays_ms.index(r["delay_ms"]), r["stiffness_n_per_m"]) for r in rows
                   if r["passivity"] == on and r["verdict"] == v]
            if pts:
                marker, color = style[v]
                ax.scatter([p[0] for p in pts], [p[1] for p in pts], marker=marker, color=color, s=90, label=v)
        ax.set_xticks(range(len(delays_ms)), [f"{d:g}" for d in delays_ms])
        ax.set_yscale("log")
        ax.set_ylim(min(stiffnesses) / 2, max(stiffnesses) * 2)
        ax.set_xlabel("network latency each way [ms] (plus one 1 ms cycle)")
        ax.set_title("with the passivity layer" if on else "without the passivity layer")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("environment stiffness k_e [N/m]")
    handles = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.suptitle("cone touch in the lockstep simulation: contact stability over delay and stiffness")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.legend(handles.values(), handles.keys(), loc="lower center", ncol=len(handles), fontsize=9)
    fig.savefig(path, dpi=100)


def run_cell(master, slave, sim, cell: Cell, duration_s: float, push_n: float) -> dict:
    """One short cone-touch run for `cell`: its verdict and the figures it rests on."""
    from dataclasses import replace

    from teleop.errors import RunAborted
    from teleop.rt.lockstep import LockstepSimulation, cycles_for
    from teleop.sim_hw.metrics import summarize
    from teleop.sim_hw.passivity_metrics import summarize_passivity
    from teleop.sim_hw.scenarios import cone_touch

    sim = replace(sim, link=replace(sim.link, delay_ms=cell.delay_ms),
                  cone=replace(sim.cone, stiffness_n_per_m=cell.stiffness_n_per_m),
                  passivity=replace(sim.passivity, enabled=cell.passivity))
    simulation = LockstepSimulation(master, slave, sim, cone_touch(push_n))
    failed = None
    try:
        rec = simulation.run(cycles_for(duration_s, simulation.period_s))
    except RunAborted as exc:
        rec, failed = exc.record, exc.reason
    faults = simulation.faults()
    if failed is None and faults:  # a core that went to its safe state: the contact drove it there
        failed = f"{faults[0]['side']}: {faults[0]['message']}"
    report = {"failed": failed}
    if rec.n_cycles >= 2:
        report.update(summarize(rec, simulation.R_slave_master, simulation.period_s,
                                simulation.link_ms.lost + simulation.link_sm.lost))
        report.update(summarize_passivity(rec, simulation.period_s))
    return {"delay_ms": cell.delay_ms, "stiffness_n_per_m": cell.stiffness_n_per_m, "passivity": cell.passivity,
            "verdict": verdict(report, push_n), "contact_stable": report.get("contact_stable"),
            "peak_contact_force_n": report.get("peak_contact_force_n"),
            "passivity_energy_min_j": report.get("passivity_energy_min_j"),
            "position_drift_end_mm": report.get("position_drift_end_mm"), "failed": failed}
