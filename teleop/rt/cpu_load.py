"""How busy each CPU and each process of a one-machine run was, and whether a CPU ran out: the `cpu` of
`teleop demo --json` and `teleop bench cycle --json`.

A run samples, once its loops run and again before the stop: each process's user + system CPU time
(/proc/PID/stat, teleop.rt.proc_stats; a node's forked recorder counted as "<node> recorder") and each CPU's busy
and idle time (/proc/stat: busy = everything but idle and iowait). Between the two, in % of one CPU:

- processes: name -> {"cpu_percent", "cpus" (the CPUs it may run on), "realtime" (SCHED_FIFO or SCHED_RR)};
- cpus: CPU number (a string, as JSON keys are) -> {"busy_percent" (every task's), "processes" (the run's allowed
  only that CPU), "realtime_percent" (the sum of those that run real-time)}, for the CPUs some process of the run
  is pinned to;
- realtime_share_percent: the share of each CPU the kernel lets real-time tasks have
  (100 sched_rt_runtime_us / sched_rt_period_us; null when throttling is off or the files are unreadable);
- saturated: the CPUs whose run's real-time processes used within SATURATION_MARGIN_PERCENT of that share (of
  100 % without one): other work on a CPU makes it busy, not saturated by the run.
None (null) when the two samples are less than MIN_SPAN_S apart: a handful of clock ticks says nothing.

Why it matters: the demo pins each node, its simulator and its recorder on one CPU at SCHED_FIFO. Where they need
more than the real-time share, the kernel stops every real-time task on that CPU for the rest of its period
(50 ms of each second by default) once the share is spent: both loops then miss about 50 deadlines at once, and
the plant runs on with its last currents. On a machine too slow for the four 1 kHz processes that is what makes
the contact and then the arm unstable; `saturation_warnings` says so in the run's report.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from teleop.rt.proc_stats import cpu_s, forked_children

SATURATION_MARGIN_PERCENT = 2.0  # busy within this of the real-time share (or of 100 %): the CPU ran out
MIN_SPAN_S = 0.5  # 50 ticks of the 100 Hz clock the times are counted in


def cpu_ticks(root: Path = Path("/")) -> dict[int, tuple[int, int]]:
    """CPU number -> (busy, total) clock ticks since boot, from /proc/stat ({} if unreadable). Idle and iowait
    are the time not busy; steal (the hypervisor's) counts as busy: the CPU was not there for this machine."""
    try:
        lines = (root / "proc/stat").read_text().splitlines()
    except OSError:
        return {}
    out = {}
    for line in lines:
        name, *values = line.split() or ("",)
        if not (name.startswith("cpu") and name[3:].isdigit() and len(values) >= 5):
            continue
        ticks = [int(v) for v in values[:8]]  # user nice system idle iowait irq softirq steal
        total = sum(ticks)
        out[int(name[3:])] = (total - ticks[3] - ticks[4], total)
    return out


def rt_budget_us(root: Path = Path("/")) -> tuple[int, int] | None:
    """(sched_rt_runtime_us, sched_rt_period_us): real-time tasks may run `runtime` of each `period` on a CPU;
    None when throttling is off (runtime -1) or the files are unreadable."""
    try:
        runtime = int((root / "proc/sys/kernel/sched_rt_runtime_us").read_text())
        period = int((root / "proc/sys/kernel/sched_rt_period_us").read_text())
    except (OSError, ValueError):
        return None
    if runtime < 0 or period <= 0:
        return None
    return min(runtime, period), period


def cpus_of(pid: int) -> list[int]:
    """The CPUs a process may run on ([] once it has ended)."""
    try:
        return sorted(os.sched_getaffinity(pid))
    except OSError:  # it ended
        return []


def _realtime(pid: int) -> bool:
    try:
        return os.sched_getscheduler(pid) in (os.SCHED_FIFO, os.SCHED_RR)
    except OSError:  # it ended
        return False


@dataclass
class CpuLoad:
    """Two samples of a run's processes and of the machine's CPUs; summary() between them."""

    root: Path = Path("/")
    pids: dict[str, int] = field(default_factory=dict)
    cpus_of: dict[str, list[int]] = field(default_factory=dict)
    realtime_of: dict[str, bool] = field(default_factory=dict)
    _t0: float | None = None
    _t1: float | None = None
    _proc0: dict[str, float] = field(default_factory=dict)
    _proc1: dict[str, float] = field(default_factory=dict)
    _cpu0: dict[int, tuple[int, int]] = field(default_factory=dict)
    _cpu1: dict[int, tuple[int, int]] = field(default_factory=dict)

    def start(self, pids: dict[str, int], nodes: tuple[str, ...] = ()) -> None:
        """The first sample, of `pids` (name -> pid) and of the forked recorder of each name in `nodes`."""
        self.pids = dict(pids)
        for name in nodes:
            if name in pids:
                children = forked_children(pids[name])
                if children:
                    self.pids[f"{name} recorder"] = children[0]
        self.cpus_of = {name: cpus_of(pid) for name, pid in self.pids.items()}
        self.realtime_of = {name: _realtime(pid) for name, pid in self.pids.items()}
        self._t0 = time.monotonic()
        self._proc0 = self._sample_processes()
        self._cpu0 = cpu_ticks(self.root)

    def stop(self) -> None:
        """The second sample (call it while the processes still run: one gone is left out)."""
        if self._t0 is None:
            return
        self._t1 = time.monotonic()
        self._proc1 = self._sample_processes()
        self._cpu1 = cpu_ticks(self.root)

    def _sample_processes(self) -> dict[str, float]:
        out = {}
        for name, pid in self.pids.items():
            used = cpu_s(pid)
            if used is not None:
                out[name] = used
        return out

    def summary(self) -> dict | None:
        """The `cpu` object (module docstring); None before both samples were taken, or less than MIN_SPAN_S
        apart."""
        if self._t0 is None or self._t1 is None or self._t1 - self._t0 < MIN_SPAN_S:
            return None
        span = self._t1 - self._t0
        processes = {name: {"cpu_percent": round(100.0 * (self._proc1[name] - self._proc0[name]) / span, 1),
                            "cpus": self.cpus_of.get(name, []), "realtime": self.realtime_of.get(name, False)}
                     for name in self.pids if name in self._proc0 and name in self._proc1}
        cpus = {}
        for cpu, (busy1, total1) in sorted(self._cpu1.items()):
            pinned = [n for n, p in processes.items() if p["cpus"] == [cpu]]
            if not pinned or cpu not in self._cpu0 or total1 <= self._cpu0[cpu][1]:
                continue
            busy0, total0 = self._cpu0[cpu]
            cpus[str(cpu)] = {"busy_percent": round(100.0 * (busy1 - busy0) / (total1 - total0), 1),
                              "processes": pinned,
                              "realtime_percent": round(sum(processes[n]["cpu_percent"] for n in pinned
                                                            if processes[n]["realtime"]), 1)}
        budget = rt_budget_us(self.root)
        share = None if budget is None else 100.0 * budget[0] / budget[1]
        limit = (100.0 if share is None else share) - SATURATION_MARGIN_PERCENT
        return {"span_s": round(span, 3), "processes": processes, "cpus": cpus,
                "realtime_share_percent": None if share is None else round(share, 1),
                "saturated": [cpu for cpu, c in cpus.items() if c["realtime_percent"] >= limit]}


def _shares(cpu: dict, names: list[str]) -> str:
    """"name N %, ..." of `names` from the `cpu` object, the largest share first."""
    on_it = sorted(names, key=lambda n: -cpu["processes"][n]["cpu_percent"])
    return ", ".join(f"{n} {cpu['processes'][n]['cpu_percent']:.0f} %" for n in on_it)


def saturation_warnings(cpu: dict | None, loop: dict | None = None, root: Path = Path("/")) -> list[str]:
    """A line per saturated CPU of `cpu` (CpuLoad.summary()), naming its processes' shares, the kernel's
    real-time budget and, from `loop` (side -> its "lateness_max_us", teleop.rt.demo_summary.loop_summary), the
    longest lateness of the nodes on it."""
    if not cpu:
        return []
    out = []
    budget = rt_budget_us(root)
    for name in cpu.get("saturated", []):
        c = cpu["cpus"][name]
        who = _shares(cpu, c["processes"]) or "no process of the run"
        late = [f"the {side} node's longest lateness {lp['lateness_max_us'] / 1000:.1f} ms"
                for side, lp in sorted((loop or {}).items())
                if side in c["processes"] and lp.get("lateness_max_us") is not None]
        if budget is not None:
            runtime, period = budget
            cause = (f"all the kernel lets real-time tasks have (sched_rt_runtime_us {runtime} of sched_rt_period_us "
                     f"{period}), so it stopped them {(period - runtime) / 1000:g} ms of every "
                     f"{period / 1000:g} ms once that was spent")
        else:
            cause = "the whole CPU (real-time throttling off): the tasks below the loops got nothing"
        out.append(f"the run's real-time processes on CPU {name} used {c['realtime_percent']:.0f} % of it ({who}; "
                   f"busy {c['busy_percent']:.0f} % in all): {cause}"
                   + (f"; {', '.join(late)}" if late else "")
                   + ". This machine is too slow for the processes on that CPU: the run's faults and figures "
                   "are the machine's, not the system's (README, \"The real-time demo\")")
    return out


def cpu_text(cpu: dict) -> str:
    """One line: each CPU's busy share with its processes', then the processes allowed several CPUs."""
    parts = []
    placed = set()
    for name, c in cpu["cpus"].items():
        placed.update(c["processes"])
        who = _shares(cpu, c["processes"])
        parts.append(f"CPU {name} busy {c['busy_percent']:.0f} %, the run's real-time {c['realtime_percent']:.0f} %"
                     + (f" ({who})" if who else ""))
    rest = [f"{n} {p['cpu_percent']:.0f} %" for n, p in cpu["processes"].items() if n not in placed]
    return (f"  cpu over {cpu['span_s']:.1f} s: " + "; ".join(parts)
            + (f"; on any CPU: {', '.join(rest)}" if rest else "")
            + (f"; saturated: CPU {', '.join(cpu['saturated'])}" if cpu["saturated"] else ""))
