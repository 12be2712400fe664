"""The benchmark commands run and print their one JSON object. Their timings are not asserted (a benchmark, on a
shared machine); what is asserted is that the figures reported are the ones the runs gave: each percentile
within the samples' range, each real-time factor the simulated time over the wall times listed beside it."""

import json
import statistics
from pathlib import Path

import pytest

from teleop.rt import cli
from teleop.sim_hw.scenarios import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ["--master", str(ROOT / "config/master.toml"), "--slave", str(ROOT / "config/slave.toml")]


@pytest.mark.slow
def test_bench_control_prints_the_step_figures(capsys):
    assert cli.main(["bench", "control", "--json", "--no-rt", *CONFIGS]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("slave_pinocchio_floor_us", "master_pinocchio_floor_us", "platform_fixed_work_us_p50"):
        assert result[key] > 0
    for side in ("slave", "master"):  # a p99 below its own p50 would be a mislabelled or mis-sorted figure
        assert 0 < result[f"{side}_step_us_p50"] <= result[f"{side}_step_us_p99"]
        assert 0 < result[f"{side}_passivity_us_p50"] <= result[f"{side}_passivity_us_p99"]
    assert result["passivity_budget_us"] == 10.0 and isinstance(result["passivity_within_budget"], bool)
    assert result["platform_fixed_work_us_p50"] <= result["platform_fixed_work_us_p99"]
    assert result["steps"] == 10000


@pytest.mark.slow
def test_bench_sim_reports_a_realtime_factor_per_scenario(capsys):
    assert cli.main(["bench", "sim", "--json", "--seconds", "0.2", "--repeat", "2", "--sim",
                     str(ROOT / "config/sim.toml"), *CONFIGS]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["scenarios"]) == set(SCENARIOS)  # every scenario of `teleop sim`
    for v in result["scenarios"].values():
        for p in ("1p", "2p"):
            r = v[p]
            assert r["cycles"] == 200 and len(r["wall_times_s"]) == 2
            sim_s = r["cycles"] * 1e-3  # the shipped 1 kHz loop
            walls = r["wall_times_s"]  # rounded to 1 ms in the output: compare at that precision
            assert r["realtime_factor"] == pytest.approx(sim_s / statistics.median(walls), rel=0.02, abs=0.02)
            assert r["realtime_factor_best"] == pytest.approx(sim_s / min(walls), rel=0.02, abs=0.02)
        assert v["platform_fixed_work_us_p50"] > 0  # the machine's speed when the scenario ran


@pytest.mark.parametrize("args, message", [
    (["bench", "sim", "--repeat", "0"], "--repeat = 0: allowed 1 to 20"),
    (["bench", "sim", "--repeat", "x"], "--repeat = 'x': expected an integer, allowed 1 to 20"),
    (["bench", "control", "--steps", "10"], "--steps = 10: allowed >= 10000"),
])
def test_bench_refuses_bad_counts_naming_the_option_and_the_range(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
