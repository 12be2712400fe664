"""The node's cycle phases: each phase's histogram gets the time between its two boundaries."""

import pytest

from teleop.rt.cycle_phases import PHASES, CyclePhases, phases_text


def test_each_phase_gets_the_time_between_its_boundaries():
    phases = CyclePhases(max_us=1000)
    durations_us = (40, 10, 3, 150, 25, 12, 9)  # one per phase, in the order of PHASES
    for k in range(100):
        t = 1_000_000_000 + k * 1_000_000
        bounds = [t]
        for i, d in enumerate(durations_us):
            bounds.append(bounds[-1] + d * 1000 + (k % 2) * 500)  # half the steps half a microsecond longer
        phases.add(*bounds)
    summary = phases.summary()
    assert list(summary) == list(PHASES) and phases.steps == 100
    for name, d in zip(PHASES, durations_us):
        assert summary[name]["p50_us"] == d  # 1 us bins: d.0 and d.5 us fall in bin d
        assert summary[name]["max_us"] == pytest.approx(d + 0.5)
        assert summary[name]["mean_us"] == pytest.approx(d + 0.25)


def test_the_phases_add_up_to_the_step():
    phases = CyclePhases()
    phases.add(0, 7_000, 9_000, 9_500, 120_000, 130_000, 131_000, 140_000)
    assert sum(p["mean_us"] for p in phases.summary().values()) == pytest.approx(140.0)


def test_no_step_is_an_empty_summary_and_the_text_names_every_phase():
    assert CyclePhases().summary() == {}
    phases = CyclePhases()
    phases.add(*range(0, 8_000, 1_000))
    line = phases_text(phases.summary())
    assert all(f"{name} 1 / 1" in line for name in PHASES), line
