"""`cyclictest` (Debian `rt-tests`) as the reference of our loop's lateness: run it, read its histogram.

With `-h MAX_US --histfile FILE` cyclictest writes one line per microsecond bin, `BIN COUNT` (one count column
per thread; we run one), then `#` lines with the totals, the maximum and the overflows (samples above MAX_US).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from teleop.errors import TeleopError
from teleop.rt.loop_statistics import NS_PER_US, Histogram

P99_RATIO_BUDGET = 1.5
"""DESIGN.md section 11: a node's loop lateness p99 at most this many times cyclictest's at the same priority."""
HISTOGRAM_US = 20000  # bins of `run_cyclictest`'s histogram: every lateness below 20 ms is binned exactly

INSTALL_HINT = "cyclictest is missing: install it with `apt-get install rt-tests` (Debian, Ubuntu) or `dnf install rt-tests`"


class CyclictestError(TeleopError):
    """cyclictest failed or wrote a histogram we cannot read (the message has its output)."""


def find() -> str | None:
    return shutil.which("cyclictest")


def parse_histogram(text: str, max_us: int) -> Histogram:
    """The histogram of a one-thread run as our Histogram (the same 1 us bins, overflows in the last bin, the
    reported maximum as the maximum)."""
    hist = Histogram(max_us)
    counts, total, maximum, overflows = {}, None, None, 0
    for line in text.splitlines():
        line = line.strip()
        if not line:
            continue
        if line.startswith("#"):
            if m := re.match(r"# Total:\s*(\d+)", line):
                total = int(m.group(1))
            elif m := re.match(r"# Max Latencies:\s*(\d+)", line):
                maximum = int(m.group(1))
            elif m := re.match(r"# Histogram Overflows:\s*(\d+)", line):
                overflows = int(m.group(1))
            continue
        fields = line.split()
        if len(fields) != 2 or not all(f.isdigit() for f in fields):
            raise CyclictestError(f"unexpected histogram line {line!r} (expected 'BIN COUNT' of one thread)")
        counts[int(fields[0])] = int(fields[1])
    if total is None or maximum is None:
        raise CyclictestError("no '# Total' or '# Max Latencies' line in cyclictest's histogram")
    if sum(counts.values()) != total:
        raise CyclictestError(f"histogram bins sum to {sum(counts.values())}, '# Total' says {total}")
    hist.add_counts(counts)
    if overflows:
        hist.add_counts({max_us: overflows})
    hist.max_ns = maximum * NS_PER_US
    return hist


def run(cycles: int, period_ns: int, priority: int | None, cpu: int, max_us: int, timeout_s: float) -> Histogram:
    """One cyclictest thread for `cycles` wake-ups at `period_ns`, SCHED_FIFO `priority` on `cpu`, memory locked."""
    exe = find()
    if exe is None:
        raise CyclictestError(INSTALL_HINT)
    with tempfile.TemporaryDirectory(prefix="teleop-cyclictest-") as tmp:
        histfile = Path(tmp) / "histogram.txt"
        cmd = [exe, "--quiet", "--mlockall", "--threads=1", f"--affinity={cpu}",
               f"--interval={period_ns // 1000}", f"--loops={cycles}", f"--histogram={max_us}",
               f"--histfile={histfile}"]
        if priority is not None:
            cmd.append(f"--priority={priority}")
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired as exc:
            raise CyclictestError(f"cyclictest did not finish within {timeout_s:.0f} s") from exc
        if out.returncode != 0 or not histfile.exists():
            raise CyclictestError(f"cyclictest exited with {out.returncode}: {(out.stderr or out.stdout).strip()}")
        return parse_histogram(histfile.read_text(), max_us)


def run_cyclictest(seconds: float, priority: int, cpu: int) -> dict:
    """cyclictest for `seconds` of 1 ms wake-ups at `priority` on `cpu` (`teleop diag rt --cyclictest`): its cycles,
    p50 / p99 / max lateness [us], overflows and the command it ran."""
    cycles = max(1, round(seconds * 1000))
    try:
        hist = run(cycles, 1_000_000, priority, cpu, HISTOGRAM_US, timeout_s=seconds + 30)
    except CyclictestError as exc:
        raise CyclictestError(f"--cyclictest: {exc} (it needs the SCHED_FIFO and mlockall privileges the checks "
                              "report; or leave the option out)") from None
    command = f"cyclictest -m -p {priority} -i 1000 -a {cpu} -t 1 -l {cycles} -q -h {HISTOGRAM_US}"
    return {"command": command, "cycles": hist.count, "p50_us": hist.percentile_us(50),
            "p99_us": hist.percentile_us(99), "max_us": hist.max_ns / NS_PER_US, "overflows": hist.overflows}
