"""--set overrides: parsed as TOML values, routed to the right config, validated by the loaders."""

from pathlib import Path

import pytest

from teleop.errors import ConfigError
from teleop.rt.config import load_slave_config, read_toml
from teleop.rt.overrides import apply_overrides, parse_value

ROOT = Path(__file__).resolve().parents[1]


def test_values_are_toml_values():
    assert parse_value("3") == 3 and parse_value("2.5e3") == 2500.0 and parse_value("true") is True
    assert parse_value("[1, 2.0]") == [1, 2.0] and parse_value('"x"') == "x" and parse_value("sponge") == "sponge"


def test_override_reaches_the_slave_config_and_is_validated():
    tables = {"slave": read_toml(ROOT / "config/slave.toml"), "sim": {}}
    out = apply_overrides(tables, ["slave.engagement.position_scale=0.5", "link.delay_cycles=3"])
    assert out["sim"] == {"link": {"delay_cycles": 3}}
    assert tables["sim"] == {}  # inputs untouched
    cfg = load_slave_config(ROOT / "config/slave.toml", out["slave"])
    assert cfg.engagement.position_scale == 0.5
    bad = apply_overrides(tables, ["slave.engagement.position_scale=-1"])
    with pytest.raises(ConfigError, match=r"engagement\.position_scale = -1\.0: allowed > 0 and <= 10"):
        load_slave_config(ROOT / "config/slave.toml", bad["slave"])
    unknown = apply_overrides(tables, ["slave.engagement.scale=2"])
    with pytest.raises(ConfigError, match=r"unknown key engagement\.scale = 2; allowed keys in \[engagement\]"):
        load_slave_config(ROOT / "config/slave.toml", unknown["slave"])


@pytest.mark.parametrize("item", ["novalue", "=3", "a..b=1", "slave=1"])
def test_malformed_override_is_refused(item):
    with pytest.raises(ConfigError, match="--set"):
        apply_overrides({"slave": {}, "sim": {}}, [item])
