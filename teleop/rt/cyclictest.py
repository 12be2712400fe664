"""cyclictest (rt-tests) on the loop test's CPU and priority: the machine's own lateness, to compare with the
Python loop's (DESIGN.md section 11 allows a node's loop a p99 at most P99_RATIO_BUDGET times cyclictest's).

`parse_histogram` is pure: cyclictest's `-h` output (one line per microsecond bucket, then `# Total`,
`# Max Latencies` and `# Histogram Overflows`) -> p50 / p99 / max in microseconds.
"""

from __future__ import annotations

import shutil
import subprocess

from teleop.errors import TeleopError

P99_RATIO_BUDGET = 1.5
HISTOGRAM_US = 20000  # buckets of cyclictest's histogram: every lateness below 20 ms is binned exactly


class CyclictestError(TeleopError):
    """cyclictest is not installed, or it failed or printed no histogram."""


def command(seconds: float, priority: int, cpu: int) -> list[str]:
    loops = max(1, round(seconds * 1000))
    return ["cyclictest", "-m", "-p", str(priority), "-i", "1000", "-a", str(cpu), "-t", "1", "-l", str(loops),
            "-q", "-h", str(HISTOGRAM_US)]


def parse_histogram(text: str) -> dict:
    """p50, p99 and max lateness [us] and the sample count from cyclictest's `-q -h N` output."""
    buckets, total, max_us, overflows = [], None, None, 0
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0].isdigit() and parts[1].isdigit():
            buckets.append((int(parts[0]), int(parts[1])))
        elif line.startswith("# Total:"):
            total = int(line.split()[-1])
        elif line.startswith("# Max Latencies:"):
            max_us = int(line.split()[-1])
        elif line.startswith("# Histogram Overflows:"):
            overflows = int(line.split()[-1])
    if not buckets or total is None or total == 0 or max_us is None:
        raise CyclictestError("cyclictest printed no histogram (expected '-h' bucket lines and '# Total:')")

    def percentile(fraction: float) -> int:
        need, seen = fraction * total, 0
        for us, count in buckets:
            seen += count
            if seen >= need:
                return us
        return max_us  # in the overflows, beyond the histogram: the max bounds it

    return {"cycles": total, "p50_us": percentile(0.5), "p99_us": percentile(0.99), "max_us": max_us,
            "overflows": overflows}


def run_cyclictest(seconds: float, priority: int, cpu: int) -> dict:
    """Run cyclictest for `seconds` at `priority` on `cpu`; its figures and the command line."""
    if shutil.which("cyclictest") is None:
        raise CyclictestError("--cyclictest: cyclictest is not installed; install rt-tests "
                              "(Debian/Ubuntu: `apt install rt-tests`) or leave the option out")
    argv = command(seconds, priority, cpu)
    try:
        done = subprocess.run(argv, capture_output=True, text=True, timeout=seconds + 30)
    except subprocess.TimeoutExpired:
        raise CyclictestError(f"--cyclictest: `{' '.join(argv)}` did not finish within {seconds + 30:.0f} s") from None
    if done.returncode != 0:
        why = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
        raise CyclictestError(f"--cyclictest: `{' '.join(argv)}` exited {done.returncode}: {why[0]} "
                              "(it needs the SCHED_FIFO and mlockall privileges the checks report)")
    return {"command": " ".join(argv), **parse_histogram(done.stdout)}
