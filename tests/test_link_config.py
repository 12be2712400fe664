"""The link's config: config/link.toml loads, each side resolves to its addresses, tagger and loss policy."""

import os
from pathlib import Path

import pytest

from teleop.errors import ConfigError
from teleop.link.config import build_link_config, resolve_side
from teleop.rt.config import load_link_config, read_toml

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_link_config_resolves_both_sides_to_a_crc_link():
    cfg = load_link_config(ROOT / "config/link.toml")
    master, slave = resolve_side(cfg, "master"), resolve_side(cfg, "slave")
    assert master.peer == ("192.168.50.2", 47111) and slave.bind == ("0.0.0.0", 47111)
    assert not master.tagger.keyed


def test_a_key_file_beside_the_config_gives_hmac_tags_and_must_be_private(tmp_path):
    table = read_toml(ROOT / "config/link.toml")
    table["key_file"] = "link.key"  # relative to the config's folder
    key = tmp_path / "link.key"
    key.write_bytes(os.urandom(32))
    os.chmod(key, 0o600)
    cfg = build_link_config(table, tmp_path / "link.toml")
    assert resolve_side(cfg, "slave", tmp_path / "link.toml").tagger.keyed
    os.chmod(key, 0o664)
    with pytest.raises(ConfigError, match="key_file.*mode 0664"):
        build_link_config(table, tmp_path / "link.toml")


@pytest.mark.parametrize("change, message", [
    (("master", "bind", "0.0.0.0:99999"), "master.bind = '0.0.0.0:99999': port 99999: allowed 0-65535"),
    (("slave", "peer", "no.such.host.invalid:1"), "slave.peer = 'no.such.host.invalid:1': cannot resolve host"),
    (("master", "hold_ms", 1.0), "unknown key master.hold_ms"),
    # the loss policy is each side's own now ([link_loss] of config/master.toml and config/slave.toml)
    (("loss", "fade_ms", 20.0), "unknown key loss"),
])
def test_bad_link_config_names_key_value_and_allowed(change, message):
    table = read_toml(ROOT / "config/link.toml")
    section, key, value = change
    table[section] = dict(table.get(section, {}), **{key: value})
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        build_link_config(table, "link.toml")
    with pytest.raises(ConfigError, match="allowed 'master', 'slave'"):
        resolve_side(load_link_config(ROOT / "config/link.toml"), "both")
