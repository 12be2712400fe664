"""`teleop analyze`: one JSON object or a short summary, a PNG, and exit 2 on bad arguments."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from teleop.rt.cli import main

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ["--master", str(ROOT / "config/master.toml"), "--slave", str(ROOT / "config/slave.toml")]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
KEYS = {"stable", "k_env_max_n_per_m", "stable_set_is_interval", "stable_intervals_n_per_m",
        "spectral_radius_at_zero_k_env", "displayed_stiffness_limit_n_per_m", "rows", "plot", "gains", "scenario",
        "displayed_stiffness"}
ROW_KEYS = {"k_env_n_per_m", "k_displayed_n_per_m", "k_displayed_analytic_n_per_m", "spectral_radius", "stable"}


def run_cli(argv: list[str]) -> int:
    """Exit code of the command line, whether it returns it or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def test_json_is_one_object_with_the_stable_range_and_the_table_and_the_png_is_written(capsys, tmp_path):
    out = tmp_path / "new_dir" / "analysis.png"
    assert run_cli(["analyze", "--json", "--out", str(out), "--k-env", "500", "50000", *CONFIGS]) == 0
    printed = capsys.readouterr().out
    assert len(printed.strip().splitlines()) == 1
    result = json.loads(printed)
    assert KEYS <= set(result)
    assert result["stable"] is True and result["k_env_max_n_per_m"] > 5e4
    assert [row["k_env_n_per_m"] for row in result["rows"]] == [500.0, 50000.0]
    for row in result["rows"]:
        assert ROW_KEYS <= set(row)
        assert row["stable"] and row["spectral_radius"] < 1.0
        assert row["k_displayed_n_per_m"] == pytest.approx(row["k_displayed_analytic_n_per_m"], rel=1e-9)
    # the analysis side by side with the same stiffness measured in the simulation, within 10 %
    shown = result["displayed_stiffness"]
    assert [d["k_e"] for d in shown] == [500.0, 50000.0]
    for d, row in zip(shown, result["rows"]):
        assert d["analysis_n_per_m"] == row["k_displayed_n_per_m"]
        assert d["simulation_n_per_m"] == pytest.approx(d["analysis_n_per_m"], rel=0.10)
    assert result["plot"] == str(out)
    assert out.read_bytes()[:8] == PNG_MAGIC


def test_rotational_axis_analyses_the_rotational_gains_without_a_wall_press(capsys, tmp_path):
    out = tmp_path / "rz.png"
    assert run_cli(["analyze", "--json", "--axis", "rz", "--out", str(out), *CONFIGS]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["axis"] == "rz" and result["stable"]
    assert result["scenario"]["human_mass_kg"] == 0.005  # a wrist's inertia [kg m^2], not an arm's mass
    assert [d["k_e"] for d in result["displayed_stiffness"]] == [1.0, 5.0, 20.0, 50.0, 200.0, 1000.0]
    assert all(d["simulation_n_per_m"] is None for d in result["displayed_stiffness"])


def test_no_simulation_leaves_the_simulation_column_empty(capsys, tmp_path):
    assert run_cli(["analyze", "--json", "--no-simulation", "--k-env", "500", "--out", str(tmp_path / "a.png"),
                    *CONFIGS]) == 0
    result = json.loads(capsys.readouterr().out)
    analysed = result["rows"][0]["k_displayed_n_per_m"]
    assert result["displayed_stiffness"] == [{"k_e": 500.0, "analysis_n_per_m": analysed, "simulation_n_per_m": None}]


def test_a_missing_simulation_config_exits_2_naming_it(capsys, tmp_path):
    missing = tmp_path / "nope.toml"
    assert run_cli(["analyze", "--sim", str(missing), "--out", str(tmp_path / "a.png"), *CONFIGS]) == 2
    err = capsys.readouterr().err
    assert "--sim" in err and str(missing) in err and "no such file" in err


def test_summary_names_the_stable_range_and_the_paper_materials(capsys, tmp_path):
    out = tmp_path / "a.png"
    assert run_cli(["analyze", "--out", str(out), "--delay-ms", "2", "--human-mass", "1.5", "--k-env", "500", "5e4",
                    *CONFIGS]) == 0
    text = capsys.readouterr().out
    assert "stable for 0 <= k_e <=" in text and "2 + 2 samples" in text and "m = 1.5 kg" in text
    assert "sponge" in text and "aluminium" in text and "simulation" in text and "K_k = " in text
    assert out.read_bytes()[:8] == PNG_MAGIC


def test_console_script_prints_json_from_the_shipped_configs(tmp_path):
    out = tmp_path / "cli.png"
    done = subprocess.run([str(ROOT / ".venv/bin/teleop"), "analyze", "--json", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert KEYS <= set(json.loads(done.stdout))
    assert out.read_bytes()[:8] == PNG_MAGIC


@pytest.mark.parametrize("flag, value, allowed", [
    ("--human-mass", "-1", ">= 0"),
    ("--human-damping", "abc", ">= 0"),
    ("--human-stiffness", "0", "> 0"),
    ("--env-damping", "nan", ">= 0"),
    ("--k-env", "-5", ">= 0"),
    ("--delay-ms", "0", "at least one"),
    ("--delay-ms", "1.5", "whole number of control periods"),
    ("--delay-ms", "5000", "<= 1000 periods"),
])
def test_bad_arguments_exit_2_naming_flag_value_and_range(capsys, tmp_path, flag, value, allowed):
    out = tmp_path / "never.png"
    assert run_cli(["analyze", flag, value, "--out", str(out), *CONFIGS]) == 2
    err = capsys.readouterr().err
    assert flag in err and value in err and allowed in err
    assert not out.exists()
