"""The benchmark commands run and print their one JSON object (their figures are not asserted: a benchmark)."""

import json
from pathlib import Path

import pytest

from teleop.rt import cli
from teleop.sim_hw.scenarios import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ["--master", str(ROOT / "config/master.toml"), "--slave", str(ROOT / "config/slave.toml")]


def test_bench_control_prints_the_step_figures(capsys):
    assert cli.main(["bench", "control", "--json", "--no-rt", *CONFIGS]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("slave_step_us_p50", "slave_step_us_p99", "master_step_us_p50", "master_step_us_p99",
                "slave_pinocchio_floor_us", "master_pinocchio_floor_us"):
        assert result[key] > 0
    assert result["steps"] >= 10000
    assert result["slave_pinocchio_floor_us"] < result["slave_step_us_p50"]


def test_bench_sim_reports_a_realtime_factor_per_scenario(capsys):
    assert cli.main(["bench", "sim", "--json", "--seconds", "0.2", "--repeat", "2", "--sim",
                     str(ROOT / "config/sim.toml"), *CONFIGS]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["scenarios"]) == set(SCENARIOS)  # every scenario of `teleop sim`
    for v in result["scenarios"].values():
        for p in ("1p", "2p"):
            r = v[p]
            assert r["cycles"] == 200 and len(r["wall_times_s"]) == 2
            assert 0 < r["realtime_factor"] <= r["realtime_factor_best"]  # the median is never above the best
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
