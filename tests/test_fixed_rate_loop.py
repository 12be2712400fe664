"""The fixed-rate loop on a virtual clock: it keeps its grid, reports exactly the overruns it is given, never
bursts, resynchronises after a long stall, and its statistics are those of the samples, without allocation."""

import tracemalloc

import numpy as np
import pytest

from teleop.errors import ConfigError
from teleop.rt.clocks import MonotonicClock, VirtualClock
from teleop.rt.fixed_rate_loop import FixedRateLoop
from teleop.rt.loop_statistics import Histogram

PERIOD_NS = 1_000_000


class ScriptedStep:
    """A step that takes the scripted time on the virtual clock and logs (deadline, wake)."""

    def __init__(self, clock: VirtualClock, exec_ns):
        self.clock, self.exec_ns, self.calls = clock, list(exec_ns), []

    def __call__(self, deadline_ns, wake_ns):
        self.clock.advance(self.exec_ns[len(self.calls)])
        self.calls.append((deadline_ns, wake_ns))


def reference(exec_ns, period_ns, start_ns, resync_after):
    """The loop's specification written plainly: deadlines, overruns and skipped deadlines, cycle by cycle."""
    t, deadline, out = start_ns, start_ns, []
    for e in exec_ns:
        t = max(t, deadline)
        out.append(deadline)
        t += e
        deadline += period_ns
        if t > deadline:
            missed = -(-(t - deadline) // period_ns)
            deadline = t if missed > resync_after else deadline + missed * period_ns
            out[-1] = (out[-1], missed)
        else:
            out[-1] = (out[-1], 0)
    return out


def test_an_idle_loop_runs_on_its_grid_exactly():
    clock = VirtualClock(start_ns=123)
    step = ScriptedStep(clock, [200_000] * 1000)
    stats = FixedRateLoop(step, PERIOD_NS, clock).run(1000, start_ns=5_000_000)
    assert [d for d, _ in step.calls] == [5_000_000 + k * PERIOD_NS for k in range(1000)]
    assert all(w == d for d, w in step.calls)
    assert (stats.cycles, stats.overruns, stats.missed_deadlines, stats.longest_miss_run) == (1000, 0, 0, 0)
    assert stats.execution.percentile_us(50) == 200 and stats.lateness.max_ns == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reports_exactly_the_overruns_it_is_given(seed):
    rng = np.random.default_rng(seed)
    n = 3000
    exec_ns = rng.integers(100_000, 900_000, n)  # on time ...
    late = rng.choice(n, 60, replace=False)
    exec_ns[late] = rng.integers(PERIOD_NS + 1, 6 * PERIOD_NS, 60)  # ... except these, by up to 5 periods
    exec_ns[100:104] = 3 * PERIOD_NS // 2  # a run of four overruns in a row
    clock = VirtualClock()
    step = ScriptedStep(clock, exec_ns.tolist())
    loop = FixedRateLoop(step, PERIOD_NS, clock, resync_after_cycles=10)
    stats = loop.run(n, start_ns=PERIOD_NS)
    expected = reference(exec_ns.tolist(), PERIOD_NS, PERIOD_NS, 10)
    assert [d for d, _ in step.calls] == [d for d, _ in expected]
    missed = [m for _, m in expected]
    assert stats.overruns == sum(1 for m in missed if m) == len(set(late) | set(range(100, 104)))
    assert stats.missed_deadlines == sum(missed)
    runs, run = [], 0
    for m in missed:
        run = run + m if m else 0
        runs.append(run)
    assert stats.longest_miss_run == max(runs) and stats.resyncs == 0
    # the grid is kept: every deadline is start + k period, and no two cycles start less than a period apart
    deadlines = np.array([d for d, _ in step.calls])
    assert np.all((deadlines - PERIOD_NS) % PERIOD_NS == 0)
    assert np.all(np.diff(deadlines) >= PERIOD_NS)
    # slots accounted for = cycles run + deadlines skipped: the loop neither gains nor loses time
    assert (loop.next_deadline_ns - PERIOD_NS) // PERIOD_NS == n + stats.missed_deadlines


def test_an_overrun_skips_to_the_next_deadline_ahead_instead_of_bursting():
    clock = VirtualClock()
    step = ScriptedStep(clock, [100_000, 3_500_000, 100_000, 100_000])
    stats = FixedRateLoop(step, PERIOD_NS, clock).run(4, start_ns=0)
    # cycle 1 ends at 4.5 ms: deadlines 2, 3, 4 ms have passed; the next cycle runs at 5 ms, not three at once
    assert [d for d, _ in step.calls] == [0, 1_000_000, 5_000_000, 6_000_000]
    assert (stats.overruns, stats.missed_deadlines, stats.longest_miss_run) == (1, 3, 3)
    assert stats.miss_run == 0  # the cycles after it were on time


def test_a_step_ending_exactly_on_the_next_deadline_is_on_time():
    clock = VirtualClock()
    step = ScriptedStep(clock, [PERIOD_NS, PERIOD_NS])
    stats = FixedRateLoop(step, PERIOD_NS, clock).run(2, start_ns=0)
    assert [d for d, _ in step.calls] == [0, PERIOD_NS] and stats.overruns == 0


def test_a_long_stall_resynchronises_the_grid_at_its_end():
    clock = VirtualClock()
    step = ScriptedStep(clock, [100_000, 250_300_000, 100_000, 100_000])
    stats = FixedRateLoop(step, PERIOD_NS, clock, resync_after_cycles=100).run(4, start_ns=0)
    stall_end = PERIOD_NS + 250_300_000
    assert [d for d, _ in step.calls] == [0, PERIOD_NS, stall_end, stall_end + PERIOD_NS]
    assert stats.resyncs == 1 and stats.overruns == 1 and stats.longest_miss_run == 250


def test_lateness_is_measured_from_the_deadline_and_its_percentiles_are_the_samples():
    rng = np.random.default_rng(7)
    latency_ns = rng.integers(0, 80_000, 5000)
    it = iter(latency_ns.tolist())
    clock = VirtualClock(wake_latency_ns=lambda _d: next(it))
    stats = FixedRateLoop(ScriptedStep(clock, [50_000] * 5000), PERIOD_NS, clock).run(5000, start_ns=0)
    us = latency_ns // 1000  # the histogram's 1 us bins
    for q in (50, 99, 99.9):
        assert stats.lateness.percentile_us(q) == np.percentile(us, q, method="inverted_cdf")
    assert stats.lateness.max_ns == latency_ns.max() and stats.lateness.count == 5000
    assert stats.overruns == 0


def test_histogram_overflow_reports_the_true_maximum():
    h = Histogram(max_us=100)
    for v in [5_000] * 98 + [250_000, 900_000]:
        h.add(v)
    assert h.overflows == 2 and h.percentile_us(50) == 5 and h.percentile_us(100) == 900.0


def test_histograms_of_two_runs_merge_into_the_histogram_of_both():
    rng = np.random.default_rng(11)
    a, b = rng.integers(0, 3_000_000, 700), rng.integers(0, 3_000_000, 300)
    one, first, second = Histogram(2000), Histogram(2000), Histogram(2000)
    for v in np.concatenate([a, b]).tolist():
        one.add(v)
    for v in a.tolist():
        first.add(v)
    for v in b.tolist():
        second.add(v)
    first.merge(second)
    assert [first.percentile_us(q) for q in (1, 50, 99, 100)] == [one.percentile_us(q) for q in (1, 50, 99, 100)]
    assert (first.count, first.overflows, first.max_ns, first.sum_ns) == (one.count, one.overflows, one.max_ns, one.sum_ns)


def test_stop_from_the_step_ends_the_loop_after_that_cycle():
    clock = VirtualClock()
    calls = []

    def step(deadline_ns, wake_ns):
        calls.append(deadline_ns)
        if len(calls) == 7:
            loop.stop()

    loop = FixedRateLoop(step, PERIOD_NS, clock)
    assert loop.run(start_ns=0).cycles == 7 and len(calls) == 7


def test_the_loop_does_not_allocate_per_cycle():
    clock = VirtualClock()
    loop = FixedRateLoop(lambda d, w: clock.advance(300_000 if d % 7 else 1_700_000), PERIOD_NS, clock)
    loop.run(100, start_ns=0)  # warm up
    tracemalloc.start()
    try:
        loop.run(2000, start_ns=clock.now_ns())
        before = tracemalloc.get_traced_memory()[0]
        loop.run(20000, start_ns=clock.now_ns())
        after = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert loop.stats.overruns > 0  # both branches ran
    assert after - before < 1024, f"{after - before} bytes kept over 20000 cycles"


@pytest.mark.parametrize("kwargs, message", [
    ({"period_ns": 0}, "period_ns = 0: allowed an integer 1 to"),
    ({"period_ns": 1e6}, "period_ns = 1000000.0: allowed an integer"),
    ({"resync_after_cycles": 0}, "resync_after_cycles = 0: allowed an integer >= 1"),
])
def test_bad_loop_settings_are_refused_naming_the_setting(kwargs, message):
    args = {"period_ns": PERIOD_NS, **kwargs}
    with pytest.raises(ConfigError, match=message):
        FixedRateLoop(lambda d, w: None, args.pop("period_ns"), VirtualClock(), **args)


@pytest.mark.parametrize("kwargs, message", [
    ({"wait": "busy"}, "wait = 'busy': allowed one of abstime, relative, spin"),
    ({"wait": "spin"}, "spin_ns = 0: wait = 'spin' needs a spin margin > 0"),
    ({"spin_ns": -5}, "spin_ns = -5: allowed an integer 0 to 1000000"),
])
def test_bad_clock_settings_are_refused_naming_the_setting(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        MonotonicClock(**kwargs)


@pytest.mark.parametrize("wait, spin_ns", [("abstime", 0), ("relative", 0), ("spin", 50_000)])
def test_the_monotonic_clock_never_wakes_before_the_deadline(wait, spin_ns):
    clock = MonotonicClock(wait, spin_ns)
    wakes = []
    stats = FixedRateLoop(lambda d, w: wakes.append((d, w)), 500_000, clock).run(50)
    assert stats.cycles == 50 and all(w >= d for d, w in wakes)
    gaps = [b - a for (a, _), (b, _) in zip(wakes, wakes[1:])]
    assert all(g >= 500_000 and g % 500_000 == 0 for g in gaps)  # on the grid (a missed deadline is skipped)


_SIGTERM_PROBE = """
import signal, sys
from teleop.rt.clocks import MonotonicClock
from teleop.rt.fixed_rate_loop import FixedRateLoop

wakes = []
loop = FixedRateLoop(lambda d, w: wakes.append((d, w)), 2_000_000, MonotonicClock())
signal.signal(signal.SIGTERM, lambda *_: loop.stop())
print("running", flush=True)
stats = loop.run(20_000)  # 40 s unless stopped
early = sum(1 for d, w in wakes if w < d)
print(stats.cycles, early, flush=True)
"""


def test_sigterm_stops_the_loop_after_the_cycle_in_progress_and_no_wake_is_early():
    """A signal interrupts clock_nanosleep (EINTR): the sleep resumes to the same deadline, the handler runs,
    and the loop ends cleanly, well before its 20000 cycles."""
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-c", _SIGTERM_PROBE], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "running"
        time.sleep(0.1)  # let it reach its sleeps (a signal before run() must stop it too: the next test)
        for _ in range(5):  # a few signals, each landing in a sleep or a step
            proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    cycles, early = map(int, out.split())
    assert proc.returncode == 0 and cycles < 20_000 and early == 0


def test_a_stop_before_run_is_not_lost():
    loop = FixedRateLoop(lambda d, w: None, PERIOD_NS, VirtualClock())
    loop.stop()  # a SIGTERM during start-up
    assert loop.run(10, start_ns=0).cycles == 0
