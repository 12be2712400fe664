"""The report of a real-time demo run (DIR/report.json, `teleop demo --json`) and its text (report.txt).

Keys: scenario, duration_s, wall_s, out; processes (each process's exit code); failures (one line per failed
check, naming the process or the node; empty for a good run); warnings (a node far behind its deadlines:
teleop.rt.demo_summary.overload_warnings; a CPU its processes saturated: teleop.rt.cpu_load.saturation_warnings);
loop, link, recording (teleop.rt.demo_summary); cpu (each process's and CPU's load over the run, the CPUs that ran
out: teleop.rt.cpu_load; null when the run never got past its start-up);
metrics: the scenario's figures as `teleop sim` reports them (teleop.sim_hw.metrics.summarize, on the record
teleop.rt.demo_metrics builds from the two recordings and the ground truth; NaN figures as null), with the
elbow tracked also the elbow figures (teleop.rt.demo_elbow: elbow_rms_deg, tool_motion_max_mm, ...);
trackers: the master node's tracker counters (teleop.rt.node_trackers; empty without trackers); files: the
plots (teleop.rt.sim_plots, the paper's Figs. 11-14 style); with the vision system camera_head, video and
head_to_photon (teleop.rt.demo_vision).
"""

from __future__ import annotations

import math
import os
import signal

import numpy as np

from teleop.errors import TeleopError
from teleop.rt.cpu_load import cpu_text, saturation_warnings
from teleop.rt.cycle_phases import phases_text
from teleop.rt.demo_live import live_urls
from teleop.rt.demo_run import DemoResult
from teleop.rt.demo_summary import link_summary, loop_summary, overload_warnings, recording_summary


def build_report(result: DemoResult, scenario, duration_s: float, vision: bool = False) -> dict:
    reports = result.node_reports
    recording = recording_summary(reports)
    failures = list(result.failures)
    for side in recording["mismatch"]:
        if side in reports:
            r = recording[side]
            failures.append(f"recording of the {side}: {r['records']} records of {r['cycles']} cycles"
                            + (f" ({r['loss_reason']})" if r.get("loss_reason") else ""))
    stopped_in_start_up = result.stop_signal is not None and not result.ran  # no figures to give
    for side in ("master", "slave"):
        process = result.processes.get(side)
        if stopped_in_start_up and (process is None or process.exit_code in (0, -signal.SIGTERM)):
            continue  # asked to stop before it had run: it reports nothing, and nothing is missing
        if side not in reports and not any(f.startswith(side) for f in failures):
            failures.append(f"{side} node: no report (see {result.files.out / 'logs' / (side + '.log')})")
    metrics, files = {}, []
    if result.ran and (not result.failures or all(
            p.exists() for p in (*result.files.recording.values(), result.files.truth["slave"]))):
        try:
            metrics, files = _metrics_and_plots(result, scenario, reports)
        except (OSError, ValueError, KeyError, TeleopError) as exc:  # a run cut short may leave a recording unreadable
            failures.append(f"metrics: the recordings of {result.files.out} could not be read ({exc})")
    loop = loop_summary(reports)
    figures = {}
    if vision:  # the camera head, the video and the head-motion-to-photon latency (teleop.rt.demo_vision)
        from teleop.rt.demo_vision import vision_report

        try:
            figures = _clean(vision_report(result))
        except (OSError, ValueError, KeyError) as exc:
            failures.append(f"vision figures: the recordings of {result.files.out} could not be read ({exc})")
    return {
        "scenario": scenario.name,
        "duration_s": duration_s,
        "wall_s": round(result.wall_s, 3),
        "out": str(result.files.out),
        "processes": {name: p.exit_code for name, p in result.processes.items()},
        "placement": placement_of(result),
        "interrupted": None if result.stop_signal is None else {
            "signal": signal.Signals(result.stop_signal).name, "during": "run" if result.ran else "start-up",
            "after_s": round(result.wall_s, 3)},
        "live": live_urls(result.files.live),
        "failures": failures,
        "warnings": overload_warnings(loop, recording, os.cpu_count()) + saturation_warnings(result.cpu_load, loop),
        "loop": loop,
        "link": link_summary(reports),
        "recording": recording,
        "cpu": result.cpu_load,
        "metrics": metrics,
        "trackers": (reports.get("master") or {}).get("trackers") or {},
        "files": files,
        **figures,
    }


def _clean(value):
    """JSON-safe: NaN and infinities as null, numpy scalars and arrays as plain numbers and lists."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _metrics_and_plots(result: DemoResult, scenario, reports: dict) -> tuple[dict, list[str]]:
    from teleop.controllers.engagement import Clutch
    from teleop.rt.demo_metrics import build_cycle_record
    from teleop.rt.node_config import load_node_setup
    from teleop.rt.sim_plots import plot_run
    from teleop.sim_hw.metrics import summarize

    files = result.files
    setup = load_node_setup(files.node_config["slave"])
    period_s = setup.period_ns * 1e-9
    R_slave_master = Clutch(setup.side_config.engagement).R_sm
    rec = build_cycle_record(files.recording, files.truth["slave"],
                             {"scenario": scenario.name, "period_s": period_s, "source": "teleop demo"})
    if rec.n_cycles < 2:
        return {}, []
    lost = sum(int((r.get("link") or {}).get("lost") or 0) for r in reports.values())
    metrics = summarize(rec, R_slave_master, period_s, lost)
    if scenario.elbow is not None and files.truth["master"].exists():
        from teleop.rt.demo_elbow import demo_elbow_figures

        metrics.update(demo_elbow_figures(rec, files.truth["master"], scenario, period_s, files.recording["master"]))
    metrics = _clean(metrics)
    plots = plot_run(rec, files.out, R_slave_master, screw=scenario.name == "screwing")
    return metrics, [str(p) for p in plots]


def placement_of(result) -> dict:
    """side -> the CPUs its node and its simulator were started on (`cpus` the demo's choice, null where the
    scheduler places them; `node_cpus`, `simulator_cpus` as started) and their SCHED_FIFO priorities (0: none);
    teleop.rt.placement."""
    files = result.files
    out = {}
    for side in ("master", "slave"):
        out[side] = {"cpus": None if files.cpus is None else list(files.cpus[side]),
                     "node_cpus": result.cpus.get(side), "simulator_cpus": result.cpus.get(f"sim-hw {side}"),
                     "node_priority": (files.node_priority or {}).get(side, 0),
                     "simulator_priority": (files.simulator_priority or {}).get(side, 0),
                     "simulator_priority_applied": result.priorities.get(f"sim-hw {side}")}
    return out


def _us(v) -> str:
    return "-" if v is None else f"{v:.0f}"


def report_text(report: dict) -> str:
    loop, link, rec = report["loop"], report["link"], report["recording"]
    lines = [f"demo {report['scenario']}: {report['wall_s']:.1f} s in real time, files in {report['out']}",
             "  processes: " + ", ".join(f"{n} exit {c if c is not None else 'killed'}"
                                         for n, c in report["processes"].items())]
    place = report.get("placement") or {}
    if place:
        lines.append("  placement: " + ", ".join(
            f"{side} node and simulator on CPU {'/'.join(map(str, p['cpus'])) if p['cpus'] else 'any'} "
            f"(FIFO {p['node_priority']} / {p['simulator_priority']})" for side, p in place.items()))
    if report.get("interrupted"):
        stop = report["interrupted"]
        when = (f"after {stop['after_s']:.1f} s of {report['duration_s']:g} s" if stop["during"] == "run"
                else f"during the start-up ({stop['after_s']:.1f} s in), before the run began")
        lines.append(f"  stopped early by {stop['signal']} {when} (every process stopped in order; the figures are "
                     "of what ran)")
    if report.get("live"):
        lines.append("  live view: " + ", ".join(f"{side} {url}" for side, url in report["live"].items()))
    for side, lp in loop.items():
        lines.append(f"  {side} loop: lateness p50 {_us(lp['lateness_p50_us'])} / p99 {_us(lp['lateness_p99_us'])}"
                     f" / max {_us(lp['lateness_max_us'])} us, {lp['overruns']} overruns"
                     f" ({lp['missed_deadlines']} deadlines missed)"
                     + (f", cycle p50 {_us(lp['cycle_us_p50'])} / p99 {_us(lp['cycle_us_p99'])} us" if lp.get("cycle_us_p50") is not None else ""))
        if lp.get("phases"):
            lines.append("  " + phases_text(lp["phases"]))
    rate = link["success_rate"]
    lines.append(f"  link: rtt p50 {_us(link['rtt_p50_us'])} / p99 {_us(link['rtt_p99_us'])} us, success rate "
                 f"{'-' if rate is None else f'{rate:.2f}'}, lost {link['lost']}")
    if report.get("cpu"):
        lines.append(cpu_text(report["cpu"]))
    lines.append(f"  recording: {rec['records']} records of {rec['cycles']} cycles"
                 + (f" (short: {', '.join(rec['mismatch'])})" if rec["mismatch"] else ""))
    m = report.get("metrics") or {}
    if m:
        num = lambda k, unit, d=2: "n/a" if m.get(k) is None else f"{m[k]:.{d}f}{unit}"  # noqa: E731
        lines.append(f"  free space {num('free_space_s', ' s', 1)}: position rms {num('position_rms_mm', ' mm')}, "
                     f"orientation rms {num('orientation_rms_deg', ' deg')}; contact {num('contact_s', ' s', 1)}: "
                     f"peak force {num('peak_contact_force_n', ' N')}, force tracking rms "
                     f"{num('force_tracking_rms_n', ' N')}, stable {m.get('contact_stable')}; screw turns "
                     f"{num('screw_turns', '')}")
        if "tool_motion_max_mm" in m:  # the elbow's figures (teleop.rt.demo_elbow), with the elbow tracked
            lines.append(f"  elbow: psi tracking rms {num('elbow_rms_deg', ' deg')} (max {num('elbow_max_deg', ' deg')}), "
                         f"operator swing {num('operator_psi_range_deg', ' deg', 1)}, slave swing "
                         f"{num('slave_psi_range_deg', ' deg', 1)}, tool motion {num('tool_motion_max_mm', ' mm')}, "
                         f"engaged {m.get('engages')} times")
    if report.get("trackers"):
        from teleop.rt.node_trackers import trackers_text

        lines.append(trackers_text(report["trackers"]).replace("  trackers:", "  master trackers:", 1))
    if "head_to_photon" in report:
        from teleop.rt.demo_vision import vision_text

        lines += vision_text(report)
    if report.get("files"):
        lines.append(f"  plots: {', '.join(report['files'])}")
    lines += [f"  failed: {f}" for f in report["failures"]]
    lines += [f"  warning: {w}" for w in report.get("warnings", [])]
    return "\n".join(lines)
