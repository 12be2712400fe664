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


def _link(master_bind, master_peer, slave_bind, slave_peer) -> dict:
    return {"master": {"bind": master_bind, "peer": master_peer}, "slave": {"bind": slave_bind, "peer": slave_peer}}


TALKS_TO_ITSELF = [
    (_link("127.0.0.1:47310", "127.0.0.1:47310", "127.0.0.1:47311", "127.0.0.1:47310"),
     "master.peer = '127.0.0.1:47310' reaches master.bind = '127.0.0.1:47310': the master would send to itself"),
    (_link("127.0.0.1:47310", "127.0.0.1:47311", "127.0.0.1:47311", "127.0.0.1:47311"),
     "slave.peer = '127.0.0.1:47311' reaches slave.bind = '127.0.0.1:47311': the slave would send to itself"),
    # bound on every interface, the peer this host's loopback on the same port: its own socket too
    (_link("0.0.0.0:47310", "localhost:47310", "127.0.0.1:47311", "127.0.0.1:47310"),
     "master.peer = 'localhost:47310' reaches master.bind = '0.0.0.0:47310': the master would send to itself"),
    # both sides on one host (their peers on loopback) on one address: the second node could not bind it
    (_link("127.0.0.1:47310", "127.0.0.1:47312", "127.0.0.1:47310", "127.0.0.1:47313"),
     "master.bind = '127.0.0.1:47310' and slave.bind = '127.0.0.1:47310' are one address on one host"),
    (_link("127.0.0.1:47310", "127.0.0.1:47312", "0.0.0.0:47310", "127.0.0.1:47313"),
     "master.bind = '127.0.0.1:47310' and slave.bind = '0.0.0.0:47310' are one address on one host"),
]


@pytest.mark.parametrize("table, message", TALKS_TO_ITSELF, ids=[m[:30] for _, m in TALKS_TO_ITSELF])
def test_a_side_whose_peer_is_its_own_socket_or_two_sides_on_one_address_are_refused(tmp_path, capsys, table,
                                                                                    message):
    """By the loader, so by the node and by `teleop config check link` (exit 2, one line naming both keys)."""
    from teleop.rt import cli

    with pytest.raises(ConfigError) as err:
        build_link_config(table, tmp_path / "link.toml")
    assert str(err.value).startswith(f"{tmp_path / 'link.toml'}: {message}"), str(err.value)
    path = tmp_path / "link.toml"
    path.write_text("".join(f'[{side}]\nbind = "{a["bind"]}"\npeer = "{a["peer"]}"\n' for side, a in table.items()))
    assert cli.main(["config", "check", "link", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


@pytest.mark.parametrize("table", [
    _link("127.0.0.1:47310", "127.0.0.1:47311", "127.0.0.1:47311", "127.0.0.1:47310"),  # the demo's, on loopback
    _link("0.0.0.0:47110", "192.168.50.2:47110", "0.0.0.0:47110", "192.168.50.1:47110"),  # two PCs, one port each
    _link("127.0.0.1:0", "127.0.0.1:47311", "127.0.0.1:0", "127.0.0.1:1"),  # port 0: any free one, never shared
])
def test_sides_on_distinct_sockets_are_accepted(table):
    cfg = build_link_config(table, "link.toml")
    assert resolve_side(cfg, "master").peer[1] == int(table["master"]["peer"].rsplit(":")[1])
