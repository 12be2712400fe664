"""The benchmark commands run and print their one JSON object (their figures are not asserted: a benchmark)."""

import json
from pathlib import Path

from teleop.rt import cli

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
    assert set(result["scenarios"]) == {"free-space", "exploration", "screwing"}
    for v in result["scenarios"].values():
        for p in ("1p", "2p"):
            r = v[p]
            assert r["cycles"] == 200 and len(r["wall_times_s"]) == 2
            assert 0 < r["realtime_factor"] <= r["realtime_factor_best"]  # the median is never above the best


def test_bench_sim_refuses_a_bad_repeat(capsys):
    try:
        cli.main(["bench", "sim", "--repeat", "0"])
    except SystemExit as exc:
        assert exc.code == 2
    assert "--repeat = 0: allowed 1 to 20" in capsys.readouterr().err


def test_bench_refuses_too_few_steps(capsys):
    try:
        cli.main(["bench", "control", "--steps", "10"])
    except SystemExit as exc:
        assert exc.code == 2
    assert "--steps = 10: allowed >= 10000" in capsys.readouterr().err
