"""Config loading: every bad input is refused at load with the file, the key, the value and what is allowed."""

import shutil
from pathlib import Path

import pytest

from teleop.controllers.master_params import MasterConfig
from teleop.controllers.slave_params import SlaveConfig
from teleop.errors import ConfigError
from teleop.rt.config import load_master_config, load_slave_config, read_toml

CONFIG = Path(__file__).resolve().parents[1] / "config"


def write_variant(tmp_path, side, replace_from, replace_to):
    text = (CONFIG / f"{side}.toml").read_text()
    assert replace_from in text, f"fixture text {replace_from!r} not in {side}.toml"
    path = tmp_path / f"{side}.toml"
    path.write_text(text.replace(replace_from, replace_to, 1))
    return path


def test_shipped_configs_load_into_frozen_objects():
    master = load_master_config(CONFIG / "master.toml")
    slave = load_slave_config(CONFIG / "slave.toml")
    assert isinstance(master, MasterConfig) and isinstance(slave, SlaveConfig)
    assert [j.name for j in master.robot.joints] == [f"q{i}" for i in range(1, 11)]
    assert len(slave.robot.joints) == 7
    assert Path(master.robot.urdf).is_file() and Path(slave.robot.urdf).is_file()
    with pytest.raises(AttributeError):
        master.admittance.mass_kg = (1.0, 1.0, 1.0)


@pytest.mark.parametrize(
    "side,old,new,expected",
    [
        ("master", "mass_kg = [3.0, 3.0, 3.0]", "mass_kgs = [3.0, 3.0, 3.0]", r"unknown key admittance\.mass_kgs = .*allowed keys in \[admittance\]: .*mass_kg"),
        ("master", "mass_kg = [3.0, 3.0, 3.0]", "mass_kg = [4.0, -1.0, 4.0]", r"admittance\.mass_kg\[1\] = -1\.0: allowed > 0"),
        ("master", "mass_kg = [3.0, 3.0, 3.0]", "mass_kg = [4.0, 4.0]", r"admittance\.mass_kg: 2 elements found, 3 wanted$"),
        ("master", "mass_kg = [3.0, 3.0, 3.0]", 'mass_kg = "heavy"', r"admittance\.mass_kg = 'heavy': expected an array"),
        ("master", "period_ns = 1_000_000", "period_ns = 1.5e6", r"loop\.period_ns = 1500000\.0: expected an integer"),
        ("master", "period_ns = 1_000_000", "period_ns = 50", r"loop\.period_ns = 50: allowed >= 100000 and <= 1e\+07"),
        ("master", "margin_m = 0.05", "margin_m = nan", r"workspace\.margin_m = nan: expected a finite number"),
        ("slave", "iterations_per_cycle = 1", "iterations_per_cycle = true", r"configuration_control\.iterations_per_cycle = True: expected an integer"),
        ("slave", 'tool_frame = "tool"', "", r"missing key robot\.tool_frame"),
        ("slave", "position_max_rad = 2.9", "position_max_rad = -3.0", r"robot\.joints\[0\]\.position_min_rad = .* must be < position_max_rad = -3\.0 \(joint shoulder_1\)"),
        ("slave", 'urdf = "package://teleop/models/slave_srs7.urdf"', 'urdf = "nowhere.urdf"', r"robot\.urdf = 'nowhere\.urdf': URDF 'nowhere\.urdf' not found"),
    ],
)
def test_bad_value_is_refused_naming_file_key_value_and_allowed(tmp_path, side, old, new, expected):
    path = write_variant(tmp_path, side, old, new)
    loader = load_master_config if side == "master" else load_slave_config
    with pytest.raises(ConfigError, match=expected) as info:
        loader(path)
    assert str(path) in str(info.value)


def test_stiffness_needs_seven_entries(tmp_path):
    path = write_variant(tmp_path, "slave", "stiffness = [10000.0, 10000.0, 10000.0, 150.0, 150.0, 150.0, 20.0]",
                         "stiffness = [10000.0, 10000.0, 10000.0, 150.0, 150.0, 150.0]")
    with pytest.raises(ConfigError, match=r"stiffness_control\.stiffness: 6 elements found, 7 wanted$"):
        load_slave_config(path)


def test_toml_syntax_error_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[admittance\nmass_kg = 1")
    with pytest.raises(ConfigError, match="broken.toml: not valid TOML"):
        read_toml(path)


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_master_config(tmp_path / "absent.toml")


def test_relative_urdf_resolves_against_the_config_file(tmp_path):
    shipped = load_slave_config(CONFIG / "slave.toml")
    shutil.copy(shipped.robot.urdf, tmp_path / "arm.urdf")
    path = write_variant(tmp_path, "slave", 'urdf = "package://teleop/models/slave_srs7.urdf"', 'urdf = "arm.urdf"')
    cfg = load_slave_config(path)
    assert Path(cfg.robot.urdf) == tmp_path / "arm.urdf"
