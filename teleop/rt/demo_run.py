"""The real-time demo's four processes on this machine: `teleop sim-hw master|slave --scenario NAME` (the
simulated robots, the operator at the master's handle, the objects at the slave's tool) and the two nodes
`teleop master|slave --config FILE` on the demo's configs (teleop.rt.demo_setup: loopback, free ports).

Order. The two nodes first (their start-up, imports and models, runs before anything of the demo holds a
real-time priority; each waits for its devices, node.startup_timeout_ms), then the device simulators, the slave's
first (each waited for until its ready line; the arms rest until their nodes power them). The run lasts `duration_s` of wall
time from the master's engaging (its log line naming ENGAGED): each node READY within ENGAGE_TIMEOUT_S of its start,
the master ENGAGED within ENGAGED_AFTER_READY_S of both READY. A process that ends before, or a node that faults
before (a fault stays until a reset, which the demo never sends), is a failure named in the result. The stop: SIGTERM to both nodes at once (each holds its safe state for
node.stop_hold_ms, switches its amplifiers off and exits), then SIGTERM to the simulators once the nodes are
gone (so no node sees its hardware vanish). Each exit code is reported; a process that does not exit within
STOP_TIMEOUT_S is killed and named. Nothing here runs in a 1 kHz loop: this is the supervising process,
which sleeps between its checks.

With the vision system (files.video_config), the two video processes run as the nodes' services would start
them (teleop/rt/video_manager.py): the receiver (master side) and then the sender (slave side) before the nodes
(each waited for until it plays), watched while the run lasts (a video process that dies is a failure naming it), and stopped first at
the end (the sender, the frames in flight, then the receiver, which writes the frames it showed to
files.video_frames), at normal scheduling: below every loop.

Each node's stdout (its `--json` report) and stderr (its log lines) go to DIR/logs/<name>.json and .log.
`on_tick(elapsed_s, pids)` is called about every TICK_S (the progress line, the soak's RSS samples).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from teleop.errors import HardwareError
from teleop.rt.child_process import supervised
from teleop.rt.demo_setup import DemoFiles
from teleop.rt.cpu_load import CpuLoad, cpus_of
from teleop.rt.placement import inherited_affinity
from teleop.rt.sim_hw_child import SimHwChild, SimHwNotReady

STOP_TIMEOUT_S = 45.0  # a node waits up to 30 s for its recorder to write what its ring holds
# Each simulator runs one SCHED_FIFO priority below its node, on its node's CPU (teleop.rt.placement): it answers
# while its node sleeps. Until 2026-12-16 they ran above the nodes (85) wherever the scheduler put them, because a
# simulator below the nodes then answered a cycle late whenever both nodes were running, and the slave's loop, fed
# a sample one period old every few cycles, went unstable; above them, a simulator woken by its node's send
# preempted that node inside the send (HAL write 119-322 us at p50, missed deadlines 800-6000 in 20 s).
ENGAGE_TIMEOUT_S = 120.0  # a node's start-up (imports, models, hardware up) on a machine busy with other work
# from both nodes READY to the master ENGAGED: the master engages by itself (node.engage = "auto") once READY with
# the slave's feedback arriving, within a second, which the scenario's first still second covers; a longer wait is
# a run that will not begin, whose cycles only fill the recorders' rings
ENGAGED_AFTER_READY_S = 30.0
TICK_S = 0.1


@dataclass
class ProcessResult:
    name: str  # "sim-hw master", "master", ...
    argv: list[str]
    pid: int
    exit_code: int | None = None  # None: it had to be killed
    failure: str = ""  # why this process counts as failed ("" if it did not)
    log: str = ""  # its log file (nodes) or its stderr (simulators)


@dataclass
class DemoResult:
    files: DemoFiles
    wall_s: float = 0.0
    processes: dict[str, ProcessResult] = field(default_factory=dict)
    node_reports: dict[str, dict] = field(default_factory=dict)  # side -> the node's --json report
    video_reports: dict[str, dict] = field(default_factory=dict)  # "sender"/"receiver" -> per stream counts
    # CLOCK_REALTIME - CLOCK_MONOTONIC [ns] at the run's start and end (the video's times are CLOCK_REALTIME)
    realtime_minus_monotonic_ns: list[int] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)  # one line per failure, naming the process
    cpu_load: dict | None = None  # the processes' and CPUs' load over the run (teleop.rt.cpu_load.CpuLoad.summary)
    cpus: dict[str, list[int]] = field(default_factory=dict)  # process name -> the CPUs it was started on
    priorities: dict[str, int] = field(default_factory=dict)  # simulator -> its SCHED_FIFO priority once ready
    stop_signal: int | None = None  # SIGINT, SIGTERM or SIGHUP that ended the run early (everything stopped in order)
    kill_now: bool = False  # a second such signal: the processes still stopping are killed instead of waited for
    ran: bool = False  # the run got past start-up (the master engaged): wall_s counts from there
    previous_handlers: dict = field(default_factory=dict)  # the signal handlers before the run's

    def restore_signals(self) -> None:
        """The signal handlers from before run_demo (idempotent)."""
        for sig, handler in self.previous_handlers.items():
            signal.signal(sig, handler)
        self.previous_handlers = {}

    @property
    def ok(self) -> bool:
        return not self.failures


class _NodeChild:
    """`teleop SIDE --config FILE --json`, its stdout and stderr into files."""

    def __init__(self, side: str, config: Path, logs: Path, extra=()):
        self.name = side
        self.argv = [sys.executable, "-m", "teleop.rt.cli", side, "--config", str(config), "--json", *extra]
        self.out_path, self.log_path = logs / f"{side}.json", logs / f"{side}.log"
        with self.out_path.open("w") as out, self.log_path.open("w") as err:
            self.proc = subprocess.Popen(self.argv, stdout=out, stderr=err, stdin=subprocess.DEVNULL, **supervised())

    def report(self) -> dict | None:
        try:
            text = self.out_path.read_text().strip()
            return json.loads(text) if text else None
        except (OSError, json.JSONDecodeError):
            return None

    def logged(self, word: str) -> bool:
        """Whether its log names `word` so far (a state it reached: READY, ENGAGED)."""
        try:
            return word in self.log_path.read_text()
        except OSError:
            return False

    def fault_line(self) -> str:
        """Its log's first change to FAULT ("" if none): a fault before the run engaged stays (only a reset, which
        the demo never sends, leaves FAULT), so the run cannot begin."""
        try:
            text = self.log_path.read_text()
        except OSError:
            return ""
        return next((line for line in text.splitlines() if "-> FAULT" in line), "")

    def last_log_line(self) -> str:
        try:
            lines = self.log_path.read_text().strip().splitlines()
        except OSError:
            return ""
        return lines[-1] if lines else ""


def _wait(proc: subprocess.Popen, timeout_s: float, kill_now=lambda: False) -> int | None:
    """Its exit code, or None after it was killed: past timeout_s, or at once when kill_now() turns true."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not kill_now():
        try:
            return proc.wait(timeout=min(0.1, max(0.0, deadline - time.monotonic())))
        except subprocess.TimeoutExpired:
            continue
    if proc.poll() is not None:
        return proc.returncode
    proc.kill()
    proc.wait()
    return None


def run_demo(files: DemoFiles, scenario: str, duration_s: float, *, seed: int = 0, on_tick=None,
             sim_extra: dict[str, list[str]] | None = None, node_extra: dict[str, list[str]] | None = None,
             ready_timeout_s: float = 60.0, stop_on_exit: bool = True, keep_signal_handlers: bool = False
             ) -> DemoResult:
    """Run the four processes for duration_s [s] of wall time and stop them (see the module docstring).
    keep_signal_handlers: the run's SIGINT/SIGTERM/SIGHUP handlers stay until result.restore_signals(), so that a
    signal while the caller still writes the report only asks again (a command's report; in-process callers get
    their own handlers back on return).
    sim_extra / node_extra: further arguments per side (faults, for tests). stop_on_exit False: a process that
    ends early is named but the others run on to the end (a fault test watching how they react). Raises
    nothing for a process that fails: the result names it."""
    logs = files.out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    result = DemoResult(files)
    result.previous_handlers = _stop_on_signals(result)
    sims: dict[str, SimHwChild] = {}
    nodes: dict[str, _NodeChild] = {}
    video: dict = {}  # role -> VideoChild, with the vision system
    t0 = time.monotonic()
    result.realtime_minus_monotonic_ns.append(_realtime_minus_monotonic_ns())
    try:
        # the video first (its start-up, GStreamer's, done before the nodes' loops run; services start in any
        # order): started after the nodes were READY, it delayed their engaging by tens of seconds on a loaded
        # machine, which their recorders' rings then had to hold
        if files.video_config is not None and not _start_video(result, files, video, logs):
            return result
        # the nodes first: their start-up (imports, models) runs before anything of the demo holds a real-time
        # priority, and they wait for their devices (node.startup_timeout_ms)
        for side in ("slave", "master"):
            if result.stop_signal is not None:
                return result
            # the whole process on its CPU, as the unit file's CPUAffinity puts it: its recorder too, which runs
            # below the node and its simulator there (measured: with the recorders free to run on the other
            # CPU, 2 of 3 runs of 20 s had stalls of 5-36 ms and one a joint-limit fault; none pinned)
            with inherited_affinity(None if files.cpus is None else files.cpus[side]):
                nodes[side] = _NodeChild(side, files.node_config[side], logs, (node_extra or {}).get(side, []))
            result.cpus[side] = cpus_of(nodes[side].proc.pid)
        # the slave's simulator first: the master's scenario clock starts once its node is READY (the operator at
        # the handle does not wait for the engage), and the master engages only once the slave's feedback comes;
        # started second, the slave came up so late on a loaded machine that the operator had pushed the idle
        # handle past a joint's range first
        for side in ("slave", "master"):
            if result.stop_signal is not None:
                return result
            priority = (files.simulator_priority or {}).get(side, 0)
            extra = ["--board-port", str(files.board_port[side]),
                     *(["--rt-priority", str(priority)] if priority else []), "--scenario", scenario,
                     "--truth", str(files.truth[side]), "--seed", str(seed), *(sim_extra or {}).get(side, [])]
            try:
                with inherited_affinity(None if files.cpus is None else files.cpus[side]):
                    sims[side] = SimHwChild(side, files.hardware_config[side], extra, timeout_s=ready_timeout_s,
                                            stopping=lambda: result.stop_signal is not None)
                result.cpus[f"sim-hw {side}"] = cpus_of(sims[side].proc.pid)
                result.priorities[f"sim-hw {side}"] = _fifo_priority_of(sims[side].proc.pid)
            except SimHwNotReady as exc:
                name = f"sim-hw {side}"
                pr = ProcessResult(name, exc.argv, exc.pid, exc.exit_code, log=exc.stderr_text)
                _write_sim_log(files, side, exc.stderr_text)  # its whole error
                if result.stop_signal is None:  # else it was stopped while it started: no failure of its own
                    pr.failure = f"{name}: {exc}"
                    result.failures.append(pr.failure)
                result.processes[name] = pr
                return result
        for side in ("slave", "master"):
            if not _wait_log(result, sims, nodes, side, "READY", video):
                return result
        if _wait_engaged(result, sims, nodes, video):
            t0 = time.monotonic()
            result.ran = True
            _supervise(result, sims, nodes, duration_s, on_tick, t0, stop_on_exit, video)
    finally:
        result.wall_s = time.monotonic() - t0
        _stop_video(result, video, logs)
        _stop_all(result, sims, nodes)
        result.realtime_minus_monotonic_ns.append(_realtime_minus_monotonic_ns())
        if not result.ran and "master" in nodes:
            # a signal, or an end or a fault, within a tick of the engaging: the run did begin, its figures are in
            # the recordings
            result.ran = nodes["master"].logged("ENGAGED")
        if not keep_signal_handlers:
            result.restore_signals()
    return result


def _stop_on_signals(result: DemoResult) -> dict:
    """SIGINT (a terminal's Ctrl-C, which reaches only this process: the children have process groups of their
    own), SIGTERM and SIGHUP (the terminal closed) end the run early: the waits and the supervision return, and the
    processes are stopped in order as at the run's end, so the recordings and the report of what ran are written.
    A second one kills the processes still stopping. The handlers before (none off the main thread, where Python
    allows no handler: the caller's own then stop it)."""
    if threading.current_thread() is not threading.main_thread():
        return {}

    def stop(signum, _frame):
        if signum == signal.SIGHUP:  # the terminal has gone: what is still printed goes nowhere, not to an EIO
            _detach_terminal()
        if result.stop_signal is None:
            result.stop_signal = signum
            _say(f"teleop demo: stopping ({signal.Signals(signum).name}): the nodes' safe stop, then the simulators; "
                 "once more to kill them at once")
        elif not result.kill_now:
            result.kill_now = True
            _say("teleop demo: killing the processes still stopping")

    return {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}


def _detach_terminal() -> None:
    """Point stdout and stderr at /dev/null (their files, whatever Python object writes to them)."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        for fd in (1, 2):
            os.dup2(null, fd)
        os.close(null)
    except OSError:
        pass


def _say(line: str) -> None:
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, RuntimeError):  # the terminal has gone (SIGHUP); a write it interrupted (reentrant)
        pass


def _fifo_priority_of(pid: int) -> int:
    """Its SCHED_FIFO priority (0: another policy, or it ended)."""
    try:
        return os.sched_getparam(pid).sched_priority if os.sched_getscheduler(pid) == os.SCHED_FIFO else 0
    except OSError:
        return 0


def _realtime_minus_monotonic_ns() -> int:
    a = time.monotonic_ns()
    r = time.clock_gettime_ns(time.CLOCK_REALTIME)
    b = time.monotonic_ns()
    return r - (a + b) // 2


# The video processes stay at normal scheduling, below every loop. Tried: SCHED_FIFO 1, as the recorders; on this
# 2-core machine the four loops, late, left it no time at all (0 frames sent in a run), where the normal class
# still gets the kernel's share for starved normal tasks (29 frames in 8 s at the shipped 640x480, 30 fps)
VIDEO_DRAIN_S = 0.3  # after the sender stops, for the frames still in flight to reach the receiver


def _start_video(result: DemoResult, files, video: dict, logs: Path) -> bool:
    """The receiver, then the sender (each returns once playing); False (a failure named) if one does not play."""
    from teleop.rt.video_manager import VideoReceiver, VideoSender

    for role, child in (("receiver", VideoReceiver(files.video_config, frames_out=files.video_frames)),
                        ("sender", VideoSender(files.video_config))):
        if result.stop_signal is not None:
            return False
        try:
            child.start()
        except HardwareError as exc:
            result.failures.append(f"video {role}: {exc}")
            return False
        video[role] = child
    return True


def _stop_video(result: DemoResult, video: dict, logs: Path) -> None:
    for role in ("sender", "receiver"):
        child = video.get(role)
        if child is None:
            continue
        code = child.stop()
        if role == "sender":
            time.sleep(VIDEO_DRAIN_S)
        (logs / f"video_{role}.log").write_text(child.stderr_text + "\n")
        result.video_reports[role] = child.report()
        result.processes[f"video {role}"] = ProcessResult(f"video {role}", child.argv, child.proc.pid, code,
                                                          log=str(logs / f"video_{role}.log"))
        if code != 0:
            result.processes[f"video {role}"].failure = (f"video {role} exited with code {code}"
                                                         + (f": {child.error_text()}" if child.error_text() else ""))


def _ended(sims, nodes, elapsed_s: float, duration_s: float, known=frozenset()) -> str:
    """The first process (not in `known`) that has ended, as a failure line naming it; "" if none."""
    for name, child in [*((f"sim-hw {s}", c) for s, c in sims.items()), *nodes.items()]:
        code = child.proc.poll()
        if code is not None and name not in known:
            detail = child.last_log_line() if isinstance(child, _NodeChild) else ""
            return (f"{name} ended after {elapsed_s:.1f} s of {duration_s:g} s with exit code {code}"
                    + (f": {detail}" if detail else ""))
    return ""


def _wait_engaged(result: DemoResult, sims, nodes, video=None) -> bool:
    """Until the master node's log says ENGAGED (True), or a process ended, a node faulted or
    ENGAGED_AFTER_READY_S passed (a failure)."""
    return _wait_log(result, sims, nodes, "master", "ENGAGED", video, ENGAGED_AFTER_READY_S, "of both nodes READY")


def _wait_log(result: DemoResult, sims, nodes, side: str, word: str, video=None,
              timeout_s: float | None = None, since: str = "of its start") -> bool:
    """Until the node's log names `word` (True), or a process ended, a node faulted or timeout_s passed
    (default ENGAGE_TIMEOUT_S; a failure). The log is read first in each pass and once more at the end: a word
    logged within the pass that also saw the end is the node's, not a failure."""
    timeout_s = ENGAGE_TIMEOUT_S if timeout_s is None else timeout_s
    start = time.monotonic()
    node = nodes[side]
    while True:
        if node.logged(word):
            return True
        if result.stop_signal is not None:
            return False
        if time.monotonic() - start >= timeout_s:
            break
        for child in (video or {}).values():  # its event lines read, so that a full pipe never stalls it
            child.poll()
        ended = _ended(sims, nodes, 0.0, 0.0)
        faulted = next(((s, line) for s, n in nodes.items() if (line := n.fault_line())), None)
        if (ended or faulted) and node.logged(word):  # it came in meanwhile: the run began (what ended is named then)
            return True
        if ended:
            result.failures.append(ended.replace(" after 0.0 s of 0 s", f" before the {side} was {word}"))
            return False
        if faulted is not None:  # waiting on would only fill its recorder's ring until the timeout
            result.failures.append(f"the {faulted[0]} node faulted before the {side} was {word}: {faulted[1]}")
            return False
        time.sleep(TICK_S)
    result.failures.append(f"the {side} node was not {word} within {timeout_s:g} s {since} "
                           f"(last log line: {node.last_log_line() or 'none'})")
    return False


def _supervise(result: DemoResult, sims, nodes, duration_s: float, on_tick, t0: float, stop_on_exit: bool,
               video: dict | None = None) -> None:
    """Until duration_s has passed or (stop_on_exit) a process has ended early (a failure, named)."""
    pids = {**{f"sim-hw {s}": c.proc.pid for s, c in sims.items()}, **{s: n.proc.pid for s, n in nodes.items()}}
    load = CpuLoad()
    load.start(pids, nodes=tuple(nodes))
    try:
        _watch(result, sims, nodes, duration_s, on_tick, t0, stop_on_exit, video, pids)
    finally:  # sampled before the stop: every process still runs
        load.stop()
        result.cpu_load = load.summary()


def _watch(result: DemoResult, sims, nodes, duration_s: float, on_tick, t0: float, stop_on_exit: bool,
           video: dict | None, pids: dict[str, int]) -> None:
    known: set[str] = set()
    while result.stop_signal is None:
        elapsed = time.monotonic() - t0
        for role, child in (video or {}).items():  # read without blocking: its status lines, whether it lives
            health = child.health()
            if f"video {role}" not in known and health.reason.startswith("exited"):
                known.add(f"video {role}")
                result.failures.append(f"video {role} ended after {elapsed:.1f} s of {duration_s:g} s: {health.reason}")
                if stop_on_exit:
                    return
        ended = _ended(sims, nodes, elapsed, duration_s, known)
        if ended:
            result.failures.append(ended)
            known.add(next(n for n in pids if ended.startswith(n + " ended")))
            if stop_on_exit:
                return
        if on_tick is not None:
            on_tick(elapsed, pids)
        if elapsed >= duration_s:
            return
        time.sleep(min(TICK_S, max(0.0, duration_s - elapsed)))


def _write_sim_log(files: DemoFiles, side: str, stderr_text: str) -> None:
    """DIR/logs/sim-hw_SIDE.log: a simulator's stderr (run_demo made DIR/logs/ first)."""
    (files.out / "logs" / f"sim-hw_{side}.log").write_text(stderr_text.strip() + "\n")


def _stop_all(result: DemoResult, sims, nodes) -> None:
    for child in nodes.values():
        if child.proc.poll() is None:
            child.proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + STOP_TIMEOUT_S
    for side, child in nodes.items():
        code = _wait(child.proc, max(0.1, deadline - time.monotonic()), lambda: result.kill_now)
        pr = ProcessResult(side, child.argv, child.proc.pid, code, log=str(child.log_path))
        report = child.report()
        if report is not None:
            result.node_reports[side] = report
        if code is None and result.kill_now:
            pr.failure = f"{side} node killed at the second signal, before its safe stop ended"
        elif code is None:
            pr.failure = f"{side} node did not exit within {STOP_TIMEOUT_S:g} s of SIGTERM (killed)"
        elif code == -signal.SIGTERM and report is None and result.stop_signal is not None:
            pass  # the run was ended while the node still started (before its handlers): nothing ran, nothing lost
        elif code != 0:
            faults = (report or {}).get("faults") or []
            pr.failure = (f"{side} node exited with code {code}"
                          + (f": {'; '.join(faults)}" if faults else f" ({child.last_log_line() or 'no log'})"))
        result.processes[side] = pr
    for side, sim in sims.items():
        code = sim.close()
        name = f"sim-hw {side}"
        pr = ProcessResult(name, list(sim.proc.args), sim.proc.pid, code, log=sim.stderr_text.strip())
        _write_sim_log(result.files, side, sim.stderr_text)  # its last line: the plant's and devices' counters
        if code != 0:
            pr.failure = f"{name} exited with code {code}" + (f": {pr.log.splitlines()[-1]}" if pr.log else "")
        result.processes[name] = pr
    for pr in result.processes.values():
        if pr.failure and not any(f.startswith(pr.name) for f in result.failures):
            result.failures.append(pr.failure)
