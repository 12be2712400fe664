"""The report of a real-time demo run (DIR/report.json, `teleop demo --json`) and its text (report.txt).

Keys: scenario, duration_s, wall_s, out; processes (each process's exit code); failures (one line per failed
check, naming the process or the node; empty for a good run); loop, link, recording (teleop.rt.demo_summary).
"""

from __future__ import annotations

from teleop.rt.demo_run import DemoResult
from teleop.rt.demo_summary import link_summary, loop_summary, recording_summary


def build_report(result: DemoResult, scenario, duration_s: float) -> dict:
    reports = result.node_reports
    recording = recording_summary(reports)
    failures = list(result.failures)
    for side in recording["mismatch"]:
        if side in reports:
            r = recording[side]
            failures.append(f"recording of the {side}: {r['records']} records of {r['cycles']} cycles")
    for side in ("master", "slave"):
        if side not in reports and not any(f.startswith(side) for f in failures):
            failures.append(f"{side} node: no report (see {result.files.out / 'logs' / (side + '.log')})")
    return {
        "scenario": scenario.name,
        "duration_s": duration_s,
        "wall_s": round(result.wall_s, 3),
        "out": str(result.files.out),
        "processes": {name: p.exit_code for name, p in result.processes.items()},
        "failures": failures,
        "loop": loop_summary(reports),
        "link": link_summary(reports),
        "recording": recording,
    }


def _us(v) -> str:
    return "-" if v is None else f"{v:.0f}"


def report_text(report: dict) -> str:
    loop, link, rec = report["loop"], report["link"], report["recording"]
    lines = [f"demo {report['scenario']}: {report['wall_s']:.1f} s in real time, files in {report['out']}",
             "  processes: " + ", ".join(f"{n} exit {c if c is not None else 'killed'}"
                                         for n, c in report["processes"].items())]
    for side, lp in loop.items():
        lines.append(f"  {side} loop: lateness p50 {_us(lp['lateness_p50_us'])} / p99 {_us(lp['lateness_p99_us'])}"
                     f" / max {_us(lp['lateness_max_us'])} us, {lp['overruns']} overruns")
    rate = link["success_rate"]
    lines.append(f"  link: rtt p50 {_us(link['rtt_p50_us'])} / p99 {_us(link['rtt_p99_us'])} us, success rate "
                 f"{'-' if rate is None else f'{rate:.2f}'}, lost {link['lost']}")
    lines.append(f"  recording: {rec['records']} records of {rec['cycles']} cycles"
                 + (f" (short: {', '.join(rec['mismatch'])})" if rec["mismatch"] else ""))
    lines += [f"  failed: {f}" for f in report["failures"]]
    return "\n".join(lines)
