"""When `teleop sim-hw` steps its plant (teleop/sim_hw/plant_phase_lock.py): locked to the host's cycles, every
answer holds exactly one plant period more than the one before, whatever phase the two loops started at and with
the host's jitter up to nearly half a period; a silent or late host does not stop the plant."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.sim_hw.plant_phase_lock import PlantPhaseLock, PlantSchedule

P = 1_000_000  # ns


class SimulatedSide:
    """The runner's use of a PlantSchedule (teleop/rt/sim_hw_runner.py), on given times: a pass before each host
    cycle and at each wake-up; each answer records the plant periods stepped so far."""

    def __init__(self, schedule, t0: int):
        self.s, self.plant_ns, self.steps, self.answers = schedule, t0, 0, []

    def _step_to(self, to_ns: int) -> int:
        n = max(0, (to_ns - self.plant_ns) // P)
        self.plant_ns += n * P
        self.steps += n
        return n

    def run_until(self, t_ns: int) -> None:
        """The wake-ups without a host cycle before t_ns."""
        while (wake := self.s.wake_ns(self.plant_ns)) <= t_ns:
            due = self.s.due(wake, self.plant_ns)
            assert due is not None
            assert self._step_to(due) >= 1

    def cycle(self, t_ns: int) -> None:
        self.run_until(t_ns)
        due = self.s.due(t_ns, self.plant_ns)
        if due is not None:
            self._step_to(due)
        self.answers.append(self.steps)
        shift, to_ns = self.s.host_cycle(t_ns, self.plant_ns)
        self.plant_ns += shift
        self._step_to(to_ns)


def host_cycles(n: int, phase_ns: int, jitter_ns: int, seed: int = 0, start_ns: int = 10 * P) -> np.ndarray:
    """n host cycles at 1 kHz from start_ns + phase_ns, each late by a uniform draw in [0, jitter_ns] (a loop's
    work)."""
    rng = np.random.default_rng(seed)
    return start_ns + phase_ns + np.arange(n) * P + rng.integers(0, jitter_ns + 1, n)


@pytest.mark.parametrize("phase_ns", [0, 1, 100_000, 250_000, 499_999, 500_000, 700_000, 999_999])
@pytest.mark.parametrize("jitter_ns", [0, 300_000, 450_000])
def test_after_the_lock_every_answer_holds_exactly_one_period_more(phase_ns, jitter_ns):
    side = SimulatedSide(PlantSchedule(P), t0=0)
    for t in host_cycles(3000, phase_ns, jitter_ns):
        side.cycle(int(t))
    per_answer = np.diff(side.answers)[100:]  # the lock needs at most ~10 cycles (50 us per cycle)
    assert per_answer.min() == 1 and per_answer.max() == 1


def test_a_free_running_grid_gives_answers_without_a_step_and_with_two():
    """The defect the lock mends: the plant on its own grid, the host's cycles near its steps, with jitter."""
    steps, answers = 0, []
    for t in host_cycles(2000, phase_ns=0, jitter_ns=200_000):
        steps = (int(t) - 100_000) // P  # whole periods of a grid 100 us after the host's grid
        answers.append(steps)
    per_answer = np.diff(answers)
    assert (per_answer == 0).sum() > 100 and (per_answer == 2).sum() > 100


def test_the_lock_shifts_by_at_most_its_bound_towards_the_cycles_and_not_at_all_on_them():
    lock = PlantPhaseLock(P, gain=0.25, max_shift_ns=50_000)
    assert lock.shift_ns(7 * P, 2 * P) == 0
    assert lock.shift_ns(7 * P + 40_000, 2 * P) == 10_000  # the cycle after the grid point: the grid moves later
    assert lock.shift_ns(7 * P - 40_000, 2 * P) == -10_000
    for e in range(-P // 2, P // 2, 7919):
        assert -50_000 <= lock.shift_ns(3 * P + e, 0) <= 50_000
        assert lock.phase_error_ns(3 * P + e, 0) == e
    assert lock.phase_error_ns(P // 2, 0) == -P // 2  # the wrap: half a period is the far side


def test_the_plant_keeps_the_wall_clock_while_locked_and_acquires_in_at_most_half_a_period():
    side = SimulatedSide(PlantSchedule(P), t0=0)
    cycles = host_cycles(10_000, phase_ns=480_000, jitter_ns=300_000, seed=3)
    for t in cycles:
        side.cycle(int(t))
    lead = side.plant_ns - int(cycles[-1])
    assert 0 < lead <= 3 * P // 2  # the period after the last cycle, computed ahead
    assert abs(side.steps - (int(cycles[-1]) // P)) <= 2  # no drift over 10 s


def test_a_silent_host_leaves_the_plant_stepping_on_the_wall_clock():
    side = SimulatedSide(PlantSchedule(P), t0=0)
    side.run_until(100 * P)  # no host yet: the plant's own grid
    assert side.steps == 100
    for t in host_cycles(50, phase_ns=300_000, jitter_ns=0, start_ns=101 * P):
        side.cycle(int(t))
    steps, end = side.steps, int(t)
    side.run_until(end + 200 * P)  # the host stopped: half a period later the plant goes on alone
    assert side.steps - steps == pytest.approx(200, abs=1)


def test_a_host_cycle_late_by_more_than_half_a_period_has_the_plant_step_without_it_then_relock():
    side = SimulatedSide(PlantSchedule(P), t0=0)
    cycles = [int(t) for t in host_cycles(400, phase_ns=200_000, jitter_ns=0)]
    cycles[200] += 700_000  # one cycle very late (an overrun of the host)
    for t in cycles:
        side.cycle(t)
    per_answer = np.diff(side.answers)
    assert per_answer[199] == 2  # the late one: the period stepped without it, then its own
    assert per_answer[200] in (0, 1)  # the next one comes on time
    assert np.all(per_answer[210:] == 1)  # locked again
    assert side.steps == pytest.approx(cycles[-1] // P, abs=2)  # nothing lost: the plant kept the wall clock


@pytest.mark.parametrize("bad", [dict(period_ns=0), dict(gain=0.0), dict(gain=1.5), dict(max_shift_ns=0)])
def test_bad_lock_parameters_are_refused(bad):
    args = dict(period_ns=P) | bad
    with pytest.raises(ValueError):
        PlantPhaseLock(**args)
