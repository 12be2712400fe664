"""`teleop bench cycle`: each node's whole cycle (HAL read, link poll, the core's state machine and pipeline, HAL
write, link send, recorder hand-off) as the real processes run it, against the device simulators.

Four processes on this machine, all on loopback: `teleop sim-hw master` and `teleop sim-hw slave` (the I/O
board simulators of config/demo/hardware/, each on a free port) and the two nodes, `teleop master` and
`teleop slave`, each the other's link peer; once both nodes have sent READY=1 (on their own notify sockets)
they run S seconds together, then get SIGTERM. The node that came up first has also run its cycles before. The cycle time is the loop's execution time of each
cycle (from its wake-up to the end of the recorder hand-off: the node's own work), read from the nodes' reports,
with each phase of it (`<side>_phases_us`: HAL read, link poll, devices, core, HAL write, link send, record; p50,
p99, max and mean each, teleop.rt.cycle_phases);
their lateness, overruns, link round trip and records are reported beside it, and `cpu`: each process's and
CPU's load while both loops ran, with `warnings` for a CPU its processes saturated (teleop.rt.cpu_load). Budget
(DESIGN.md section 11): p99 <= 400 us per node.

Placement: by default each node and its simulator share a CPU of their own (master on the first, slave on the
last; their recorders with them), the simulator below its node's priority, as `teleop demo` runs them
(teleop.rt.placement): the nearest one machine comes to two lab PCs with their devices. With `--isolate SIDE` that
node's loop has the last CPU to itself and everything else runs on the others, as on a lab PC whose loop has a
CPU kept for it; on 2 CPUs the other node then shares its CPU with the simulators. With `--shared` the scheduler
places all six processes (two nodes, two simulators, two recorders). `placement` in the JSON says which.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from teleop.errors import ConfigError, TeleopError
from teleop.rt.child_process import supervised
from teleop.rt.cpu_load import CpuLoad, cpu_text, saturation_warnings
from teleop.rt.cycle_phases import phases_text
from teleop.rt.config import SHIPPED_CONFIG_DIR

BUDGET_P99_US = 400.0
DEMO_DIR = SHIPPED_CONFIG_DIR / "demo"
SIM_RT_PRIORITY = 70  # the simulated devices below the nodes' 80, as in `teleop bench hal`
SIDES = ("master", "slave")
READY_TIMEOUT_S = 120.0  # for the simulators and the nodes to come up


def _free_udp_ports(n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def placement(isolate: str | None, shared: bool = False) -> dict[str, tuple[int, ...]] | None:
    """Where the processes go. With `isolate` (a side): that node alone on the last CPU, everything else (the other
    node, both simulators, the recorders) on the others; {"<side>": cpus, "<other>": cpus, "rest": cpus}. Else,
    unless `shared`, each node with its simulator and recorder on a CPU of their own (placement.paired_cpus());
    {"master": (cpu,), "slave": (cpu,)}. None: the scheduler places everything (`shared`, or paired on one CPU).
    ConfigError for a side that is none, for both options, or for --isolate on a machine with fewer than 2 CPUs."""
    from teleop.rt.placement import paired_cpus

    if isolate is None:
        if shared:
            return None
        return paired_cpus()
    if shared:
        raise ConfigError(f"--isolate {isolate} and --shared: allowed one of them, not both")
    if isolate not in SIDES:
        raise ConfigError(f"--isolate = {isolate!r}: allowed {' or '.join(SIDES)}")
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        raise ConfigError(f"--isolate {isolate}: needs at least 2 CPUs to run on, this process may use {cpus}")
    other = next(side for side in SIDES if side != isolate)
    return {isolate: (cpus[-1],), other: tuple(cpus[:-1]), "rest": tuple(cpus[:-1])}


def placement_mode(cpus: dict | None) -> str:
    """'isolated', 'paired' or 'shared', of a placement()."""
    return "shared" if cpus is None else "isolated" if "rest" in cpus else "paired"


def write_pair(folder: Path, seconds: float, cpus: dict | None = None) -> dict[str, tuple[Path, Path]]:
    """side -> (node file, hardware file) of the demo's pair in `folder`, on free loopback ports; `cpus`
    (placement()) pins each node's loop."""
    from teleop.drivers.hardware_config import read_toml_file

    board_m, board_s, link_m, link_s = _free_udp_ports(4)
    (folder / "link.toml").write_text(
        f'[master]\nbind = "127.0.0.1:{link_m}"\npeer = "127.0.0.1:{link_s}"\n'
        f'[slave]\nbind = "127.0.0.1:{link_s}"\npeer = "127.0.0.1:{link_m}"\n')
    out = {}
    for side, port in (("master", board_m), ("slave", board_s)):
        hw_src = DEMO_DIR / "hardware" / f"{side}_io_board.toml"
        robot = (hw_src.parent / read_toml_file(hw_src)["hardware"]["robot_config"]).resolve()
        text = hw_src.read_text().replace(f'robot_config = "../../{side}.toml"', f"robot_config = {json.dumps(str(robot))}")
        text = text.replace(f"port = {47300 if side == 'master' else 47301}", f"port = {port}", 1)
        hw = folder / f"{side}_io_board.toml"
        hw.write_text(text)
        node = folder / f"node_{side}.toml"
        pin = f"cpus = {list(cpus[side])}\n" if cpus else ""
        node.write_text("[node]\n" f'side = "{side}"\nhardware = "{hw.name}"\nlink = "link.toml"\n'
                        "overrun_fault_cycles = 100000\nencoder_jump_slack_ms = 100.0\n"
                        "startup_timeout_ms = 60000.0\n"
                        "[node.realtime]\nlock_on_fault = true\ncpu_dma_latency_us = 0\n"  # as the shipped nodes
                        f"{pin}"
                        f'[node.recording]\nfolder = "."\nfile = "{side}.mcap"\n'
                        # the whole run and a minute of start-up fit: the recorder process may fall behind on a
                        # loaded machine and catch up at the stop (records == cycles is checked)
                        f"ring_cycles = {min(1 << 20, int(seconds * 1000) + 60_000)}\n")
        out[side] = (node, hw)
    return out


def _wait_ready(notify: dict, nodes: dict, timeout_s: float) -> None:
    """Until every node has sent READY=1 on its notify socket (its hardware active, its loop starting)."""
    ready: set[str] = set()
    deadline = time.monotonic() + timeout_s
    while ready != set(notify) and time.monotonic() < deadline:
        for side, sock in notify.items():
            try:
                if "READY=1" in sock.recv(4096).decode().split("\n"):
                    ready.add(side)
            except BlockingIOError:
                pass
        if any(p.poll() is not None for p in nodes.values()):
            break
        time.sleep(0.01)
    if ready != set(notify):
        raise TeleopError(f"bench cycle: the node(s) {sorted(set(notify) - ready)} did not get ready in "
                          f"{timeout_s:g} s")


def run(seconds: float, progress=None, isolate: str | None = None, shared: bool = False) -> dict:
    """Run the four processes; once both nodes are READY, `seconds` more, then SIGTERM; the result object.
    isolate: a side whose node gets the last CPU to itself; shared: the scheduler places every process; neither:
    each node with its simulator on a CPU (placement())."""
    from teleop.rt.placement import inherited_affinity
    from teleop.rt.sim_hw_child import SimHwChild

    cpus = placement(isolate, shared)
    mode = placement_mode(cpus)
    # paired: each node's processes (the node, its recorder, its simulator) start on its CPU
    side_cpus = (lambda side: cpus[side]) if mode == "paired" else (lambda side: None)
    affinity = os.sched_getaffinity(0)
    load = CpuLoad()
    with tempfile.TemporaryDirectory(prefix="teleop-bench-cycle-") as tmp:
        folder = Path(tmp)
        files = write_pair(folder, seconds, cpus)
        nodes, sims, notify = {}, [], {}
        if mode == "isolated":  # the processes started from here inherit it: the simulators, the nodes' start-up
            os.sched_setaffinity(0, set(cpus["rest"]))  # and their recorders (forked before the loop is pinned)
        try:
            for side in SIDES:  # the nodes first: they wait for their devices
                sock = notify[side] = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                sock.bind(str(folder / f"notify-{side}"))
                sock.setblocking(False)
                env = dict(os.environ, NOTIFY_SOCKET=str(folder / f"notify-{side}"))
                with inherited_affinity(side_cpus(side)):
                    nodes[side] = subprocess.Popen([sys.executable, "-m", "teleop.rt.cli", side, "--config",
                                                    str(files[side][0]), "--json"], stdout=subprocess.PIPE,
                                                   stderr=subprocess.PIPE, text=True, **supervised(env))
            for side in SIDES:
                # as long as the nodes get: beside other real-time processes sim-hw's start-up can take over 30 s
                with inherited_affinity(side_cpus(side)):
                    sims.append(SimHwChild(side, files[side][1], ("--rt-priority", str(SIM_RT_PRIORITY)),
                                           timeout_s=READY_TIMEOUT_S))
            _wait_ready(notify, nodes, READY_TIMEOUT_S)  # the two loops overlap from here on
            load.start({**{side: p.pid for side, p in nodes.items()},
                        **{f"sim-hw {side}": sim.proc.pid for side, sim in zip(SIDES, sims)}}, nodes=SIDES)
            t0 = time.monotonic()
            while time.monotonic() - t0 < seconds and all(p.poll() is None for p in nodes.values()):
                if progress is not None:
                    progress(time.monotonic() - t0, seconds)
                time.sleep(0.1)
            load.stop()
            for p in nodes.values():
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM)
            reports, logs = {}, {}
            for side, p in nodes.items():
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM)
                out, logs[side] = p.communicate(timeout=300)  # a recorder behind on a loaded machine catches up
                lines = [line for line in out.splitlines() if line.strip()]
                if not lines:
                    raise TeleopError(f"bench cycle: the {side} node gave no report (exit code {p.returncode}): "
                                      f"{logs[side].strip()[-2000:]}")
                reports[side] = json.loads(lines[-1])
        finally:  # an error or Ctrl-C: the nodes' safe stop first (SIGTERM), a kill only for one that hangs in it
            running = [p for p in nodes.values() if p.poll() is None]
            for p in running:
                p.send_signal(signal.SIGTERM)
            for p in running:
                try:
                    p.communicate(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.communicate()
            for s in sims:
                s.close()
            for sock in notify.values():
                sock.close()
            os.sched_setaffinity(0, affinity)
    result = {"seconds": seconds, "budget_p99_us": BUDGET_P99_US, "cpus": os.cpu_count(),
              "placement": "shared" if cpus is None else {k: list(v) for k, v in cpus.items()},
              "placement_mode": mode}
    ok = True
    for side in SIDES:
        r = reports[side]
        loop, link, rec = r["loop"], r["link"], r["recording"]
        result[f"{side}_cycle_us_p50"] = loop["cycle_us_p50"]
        result[f"{side}_cycle_us_p99"] = loop["cycle_us_p99"]
        result[f"{side}_cycle_us_max"] = loop["cycle_us_max"]
        result[f"{side}_phases_us"] = loop.get("phases") or {}  # where the cycle goes (teleop.rt.cycle_phases)
        result[f"{side}_lateness_us_p99"] = loop["lateness_p99_us"]
        result[f"{side}_overruns"] = loop["overruns"]
        result[f"{side}_cycles"] = loop["cycles"]
        result[f"{side}_records"] = rec["records"]
        result[f"{side}_rtt_us_p50"] = link["rtt_p50_us"]
        result[f"{side}_link_accepted"] = link["accepted"]
        result[f"{side}_link_rejected"] = link["rejected"]
        result[f"{side}_dropped_records"] = rec["dropped"]
        result[f"{side}_states"] = [c["state"] for c in r["state_changes"]]
        result[f"{side}_faults"] = r["faults"]
        result[f"{side}_realtime"] = r["realtime"]
        ok &= rec["records"] == rec["cycles"]  # a fault (the handle has no operator here) is reported, not failed
    result["cpu"] = load.summary()  # the CPUs' and processes' load while both loops ran (teleop.rt.cpu_load)
    result["warnings"] = saturation_warnings(result["cpu"], {s: reports[s]["loop"] for s in SIDES})
    result["within_budget"] = all(result[f"{s}_cycle_us_p99"] is not None and
                                  result[f"{s}_cycle_us_p99"] <= BUDGET_P99_US for s in SIDES)
    result["ok"] = bool(ok and result["within_budget"])
    return result


def text(result: dict) -> str:
    lines = [f"whole node cycle over {result['seconds']:g} s, both nodes against `teleop sim-hw` on loopback "
             f"(budget p99 <= {result['budget_p99_us']:.0f} us):"]
    for side in SIDES:
        g = lambda k: result[f"{side}_{k}"]  # noqa: E731
        lines.append(f"  {side:6s}  cycle p50 {g('cycle_us_p50'):6.0f} us  p99 {g('cycle_us_p99'):6.0f} us  max "
                     f"{g('cycle_us_max'):7.0f} us   lateness p99 {g('lateness_us_p99'):5.0f} us   overruns "
                     f"{g('overruns')}   records {g('records')} of {g('cycles')}   states {' -> '.join(g('states'))}")
        if g("phases_us"):
            lines.append("        " + phases_text(g("phases_us")).strip())
        for f in g("faults"):
            lines.append(f"          fault: {f}")
    rt = result["slave_realtime"]
    lines.append(f"  scheduling: SCHED_FIFO {rt.get('fifo_priority')}, memory locked {rt.get('memory_locked')}"
                 if rt.get("fifo_priority") else "  scheduling: normal (no SCHED_FIFO)")
    place = result["placement"]
    if place == "shared":
        lines.append("  placement: shared (the scheduler places every process)")
    elif result.get("placement_mode") == "paired":
        lines.append("  placement: " + ", ".join(f"{k} node and simulator on CPU {'/'.join(map(str, v))}"
                                                 for k, v in place.items()))
    else:
        lines.append("  placement: " + ", ".join(f"{k} on CPU {'/'.join(map(str, v))}" for k, v in place.items()))
    if result.get("cpu"):
        lines.append(cpu_text(result["cpu"]))
    lines += [f"  warning: {w}" for w in result.get("warnings", [])]
    lines.append("  within budget" if result["within_budget"] else "  OVER BUDGET")
    return "\n".join(lines)
