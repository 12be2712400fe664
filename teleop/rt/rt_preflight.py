"""Real-time preflight of a machine: what `teleop diag rt` checks before the 1 kHz loop test.

Each check returns a Check with a grade (ok / warning / fail), the value found and a message that says what to
do next. Kernel and CPU facts are read below `root` (the file system root; tests pass a crafted tree).
Privileges are tried, not guessed: SCHED_FIFO is set and then undone, memory locked and then unlocked.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import resource
from dataclasses import dataclass
from pathlib import Path

from teleop.rt.loop_test import FAIL, OK, WARNING
from teleop.rt.realtime import MCL_CURRENT, MCL_FUTURE


@dataclass(frozen=True)
class Check:
    name: str
    grade: str
    value: object
    message: str

    def as_dict(self) -> dict:
        return {"name": self.name, "grade": self.grade, "value": self.value, "message": self.message}


def _read(root: Path, rel: str) -> str | None:
    try:
        return (root / rel).read_text().strip()
    except OSError:
        return None


def _limit(value: int) -> str | int:
    return "unlimited" if value == resource.RLIM_INFINITY else int(value)


def check_kernel(root: Path = Path("/"), uname_version: str | None = None) -> Check:
    version = uname_version if uname_version is not None else os.uname().version
    realtime = _read(root, "sys/kernel/realtime")
    if realtime == "1" or "PREEMPT_RT" in version or "PREEMPT RT" in version:
        return Check("kernel", OK, version, "PREEMPT_RT kernel")
    hint = (" (PREEMPT_DYNAMIC: booting with `preempt=full` helps a little, a PREEMPT_RT kernel much more)"
            if "PREEMPT_DYNAMIC" in version else "")
    return Check("kernel", WARNING, version,
                 "not a PREEMPT_RT kernel: wake-ups can be hundreds of us late under load" + hint + "; install and "
                 "boot one (Debian: `apt install linux-image-rt-amd64`; Ubuntu: `pro enable realtime-kernel`)")


def check_sched_fifo(priority: int) -> Check:
    """Try SCHED_FIFO at `priority`, then put the scheduling back as it was."""
    soft, hard = resource.getrlimit(resource.RLIMIT_RTPRIO)
    value = {"priority": priority, "rlimit_rtprio": [_limit(soft), _limit(hard)], "root": os.geteuid() == 0}
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return Check("sched_fifo", FAIL, value,
                     f"SCHED_FIFO {priority} refused ({exc.strerror}; RLIMIT_RTPRIO {_limit(soft)}): the node would run "
                     f"without real-time priority; give it `LimitRTPRIO={priority}` in its systemd unit, or for a "
                     f"user `@realtime - rtprio {priority}` in /etc/security/limits.d/ (and add the user to group "
                     "realtime, log in again)")
    os.sched_setscheduler(0, policy, param)
    return Check("sched_fifo", OK, value, f"SCHED_FIFO {priority} permitted")


def check_memlock() -> Check:
    """Try mlockall(MCL_CURRENT | MCL_FUTURE), then unlock."""
    soft, hard = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    value = {"rlimit_memlock_bytes": [_limit(soft), _limit(hard)]}
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        err = os.strerror(ctypes.get_errno())
        return Check("memlock", FAIL, value,
                     f"mlockall refused ({err}; RLIMIT_MEMLOCK {_limit(soft)}): page faults would stall the loop; "
                     "give the node `LimitMEMLOCK=infinity` in its systemd unit, or for a user "
                     "`@realtime - memlock unlimited` in /etc/security/limits.d/")
    libc.munlockall()
    return Check("memlock", OK, value, "mlockall permitted")


def check_governor(root: Path = Path("/")) -> Check:
    cpu_dir = root / "sys/devices/system/cpu"
    governors = {}
    for path in sorted(cpu_dir.glob("cpu[0-9]*/cpufreq/scaling_governor")):
        governors[path.parent.parent.name] = _read(root, str(path.relative_to(root)))
    if not governors:
        return Check("cpu_governor", OK, None,
                     "no cpufreq scaling (a virtual machine or a fixed-frequency CPU): nothing to set")
    slow = {cpu: g for cpu, g in governors.items() if g != "performance"}
    if not slow:
        return Check("cpu_governor", OK, governors, "every CPU on the performance governor")
    return Check("cpu_governor", WARNING, governors,
                 f"{', '.join(f'{c}: {g}' for c, g in slow.items())}: frequency changes add latency; set "
                 "`sudo cpupower frequency-set -g performance` (or write performance to "
                 "/sys/devices/system/cpu/cpu*/cpufreq/scaling_governor) and make it persist (cpufrequtils or a unit)")


def _cmdline_cpus(cmdline: str, key: str) -> str | None:
    for word in cmdline.split():
        if word.startswith(key + "="):
            return word.split("=", 1)[1]
    return None


def parse_cpu_list(text: str | None) -> tuple[int, ...]:
    """'1,3-5' -> (1, 3, 4, 5); '' or None -> (); flags such as 'managed_irq,domain,' are skipped."""
    cpus: set[int] = set()
    for part in (text or "").split(","):
        part = part.strip()
        if "-" in part:
            lo, _, hi = part.partition("-")
            if lo.isdigit() and hi.split(":")[0].isdigit():
                cpus.update(range(int(lo), int(hi.split(":")[0]) + 1))
        elif part.isdigit():
            cpus.add(int(part))
    return tuple(sorted(cpus))


def isolated_cpus(root: Path = Path("/")) -> tuple[int, ...]:
    return parse_cpu_list(_read(root, "sys/devices/system/cpu/isolated"))


def check_isolation(root: Path = Path("/")) -> Check:
    cmdline = _read(root, "proc/cmdline") or ""
    isolated = isolated_cpus(root)
    value = {"isolated": list(isolated), **{k: _cmdline_cpus(cmdline, k) for k in ("isolcpus", "nohz_full", "rcu_nocbs")}}
    last = (os.cpu_count() or 1) - 1
    if not isolated:
        return Check("isolated_cpus", WARNING, value,
                     f"no isolated CPU: other tasks and interrupts share the loop's CPU; add `isolcpus={last} "
                     f"nohz_full={last} rcu_nocbs={last}` to the kernel command line (GRUB_CMDLINE_LINUX in "
                     f"/etc/default/grub, `update-grub`, reboot) and pin the node there (`CPUAffinity={last}` in its unit)")
    if value["nohz_full"] is None:
        return Check("isolated_cpus", OK, value,
                     f"CPUs {list(isolated)} isolated; `nohz_full` and `rcu_nocbs` on them would also stop the tick there")
    return Check("isolated_cpus", OK, value, f"CPUs {list(isolated)} isolated; pin the node to one (CPUAffinity=)")


def check_rt_throttling(root: Path = Path("/")) -> Check:
    runtime = _read(root, "proc/sys/kernel/sched_rt_runtime_us")
    if runtime is None:
        return Check("rt_throttling", OK, None, "sched_rt_runtime_us not readable: nothing to check")
    if runtime == "-1":
        return Check("rt_throttling", OK, -1, "real-time throttling off")
    return Check("rt_throttling", OK, int(runtime) if runtime.lstrip("-").isdigit() else runtime,
                 f"real-time tasks may use {runtime} us of each second on a CPU (the kernel's guard against a "
                 "runaway SCHED_FIFO task); a loop that sleeps every cycle never reaches it alone, but real-time "
                 "tasks that together keep a CPU busy do, and then all stop for the rest of the second "
                 "(`teleop demo` and `teleop bench cycle` name such a CPU; on 6.12+ see also fair_server)")


FAIR_SERVER_SINCE = (6, 12)  # the release whose fair-class deadline server replaced RT throttling
FAIR_SERVER_DIR = "sys/kernel/debug/sched/fair_server"


def _release(text: str) -> tuple[int, int] | None:
    parts = text.split(".")
    try:
        return int(parts[0]), int("".join(ch for ch in parts[1] if ch.isdigit()) or "0")
    except (IndexError, ValueError):
        return None


def check_fair_server(root: Path = Path("/"), release: str | None = None) -> Check:
    """Linux 6.12+ keeps, per CPU, a share of each period for normal (SCHED_OTHER) tasks that real-time ones
    starve (default 50 ms of 1 s), at a priority above every SCHED_FIFO task: a recorder or logger starved on
    a loop's CPU then runs for that long in one go, and the loop misses 50 deadlines. Reads the server's
    runtime per CPU where debugfs shows it, else judges by the kernel's release."""
    rel = release if release is not None else os.uname().release
    version = _release(rel)
    runtimes = {}
    cpu_dir = root / FAIR_SERVER_DIR
    if cpu_dir.is_dir():
        for cpu in sorted(cpu_dir.glob("cpu*")):
            runtime = _read(root, f"{FAIR_SERVER_DIR}/{cpu.name}/runtime")
            if runtime is not None and runtime.isdigit():
                runtimes[cpu.name] = int(runtime)
    if not runtimes and (version is None or version < FAIR_SERVER_SINCE):
        return Check("fair_server", OK, None, f"kernel {rel}: no fair-class server (before 6.12)")
    active = {cpu: ns for cpu, ns in runtimes.items() if ns > 0}
    if runtimes and not active:
        return Check("fair_server", OK, runtimes, "the fair-class server is off on every CPU")
    longest_ms = max(active.values()) / 1e6 if active else 50.0
    found = (f"on for {', '.join(sorted(active))} ({longest_ms:g} ms per period)" if active else
             f"on by default in kernel {rel} (50 ms of each second per CPU; debugfs not readable here to confirm)")
    return Check("fair_server", WARNING, runtimes or rel,
                 f"the fair-class server is {found}: a normal task starved on the loop's CPU (a recorder, a logger) "
                 f"runs up to {longest_ms:g} ms in one burst above every real-time priority. Keep normal tasks "
                 "off the loop's CPU (isolcpus, CPUAffinity= of the other services), give the node's helper "
                 "processes a real-time priority below the loop's, or set the loop CPU's server runtime to 0 "
                 f"(root: `echo 0 > /{FAIR_SERVER_DIR}/cpuN/runtime`)")


def system_checks(priority: int, root: Path = Path("/")) -> list[Check]:
    return [check_kernel(root), check_sched_fifo(priority), check_memlock(), check_governor(root),
            check_isolation(root), check_rt_throttling(root), check_fair_server(root)]
