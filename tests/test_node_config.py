"""The node file ([node] table): the shipped ones load with everything they name, paths relative to the file;
a bad one is refused naming the file, the key, the value and what is allowed, by the loader and by
`teleop master|slave --config` (exit 2) and `teleop config check node`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from teleop.errors import ConfigError
from teleop.rt import cli
from teleop.rt.node_config import load_node_setup

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ["config/node_master.toml", "config/node_slave.toml", "config/demo/node_master.toml",
           "config/demo/node_slave.toml", "config/demo/node_master_can.toml", "config/demo/node_slave_can.toml"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_node_files_load_with_their_hardware_link_and_side(name):
    setup = load_node_setup(ROOT / name, now=0.0)
    side = setup.node.side
    assert name.split("node_")[1].startswith(side)
    assert setup.hardware.side == side and setup.hardware.n_joints == (10 if side == "master" else 7)
    assert setup.side_config.loop.period_ns == setup.hardware.period_ns == setup.period_ns
    assert setup.link.bind[1] != setup.link.peer[1]
    # relative paths are the node file's: the hardware file sits where the node file says
    assert setup.hardware_path == (ROOT / name).parent / setup.node.hardware or \
        setup.hardware_path.resolve() == ((ROOT / name).parent / setup.node.hardware).resolve()
    assert setup.recording_path.suffix == ".mcap"
    if "can" in name and "demo" in name:
        assert {b.interface for b in setup.hardware.buses} == {"teleop_ipc"}
        assert all(b.channel.startswith("demo-") for b in setup.hardware.buses)


def test_the_demo_pair_talks_to_each_other_on_loopback():
    master = load_node_setup(ROOT / "config/demo/node_master.toml")
    slave = load_node_setup(ROOT / "config/demo/node_slave.toml")
    assert master.link.peer == slave.link.bind and slave.link.peer == master.link.bind
    assert master.link.bind[0] == "127.0.0.1"
    assert master.hardware.io_board.port != slave.hardware.io_board.port


def test_the_recording_file_name_gets_the_side_and_the_start_time(tmp_path):
    path = _write(tmp_path, {})
    setup = load_node_setup(path, now=0.0)
    assert setup.recording_path == tmp_path / "runs" / "slave-19700101T000000Z.mcap"
    assert load_node_setup(path, recording=tmp_path / "x.mcap").recording_path == tmp_path / "x.mcap"


def test_command_line_overrides_win_over_the_file(tmp_path):
    path = _write(tmp_path, {"duration_s": 5.0})
    assert load_node_setup(path).duration_s == 5.0
    assert load_node_setup(path, duration_s=1.5).duration_s == 1.5
    setup = load_node_setup(path, live="127.0.0.1:0", require_rt=True)
    assert setup.live == "127.0.0.1:0" and setup.realtime.require


def _write(tmp_path: Path, node: dict, side: str = "slave", extra: str = "") -> Path:
    table = {"side": side, "hardware": str(ROOT / f"config/demo/hardware/{side}_io_board.toml"),
             "link": str(ROOT / "config/demo/link.toml")} | node
    lines = ["[node]"] + [f"{k} = {json.dumps(v)}" for k, v in table.items() if v is not None]
    path = tmp_path / "node.toml"
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


BAD = [
    ({"side": "arm"}, "", ["node.side = 'arm'", "allowed 'master', 'slave'"]),
    ({"overrun_fault_cycles": 0}, "", ["node.overrun_fault_cycles = 0", "allowed >= 1"]),
    ({"duration_s": -1.0}, "", ["node.duration_s = -1.0", "allowed > 0"]),
    ({"engage": "auto"}, "", ["node.engage = 'auto'", "allowed only for the master"]),
    ({"spin": True}, "", ["unknown key node.spin", "allowed keys in [node]"]),
    ({"stop_hold_ms": "long"}, "", ["node.stop_hold_ms = 'long'", "expected a number"]),
    ({}, "[node.realtime]\nfifo_priority = 120\n", ["node.realtime.fifo_priority = 120", "allowed >= 0 and <= 99"]),
    ({}, "[node.realtime]\ncpus = [0, 0]\n", ["realtime.cpus = [0, 0]", "distinct"]),
    ({}, '[node.recording]\nfile = "x.txt"\n', ["recording.file = 'x.txt'", "ending in .mcap"]),
    ({}, '[node.recording]\nfile = "{host}.mcap"\n', ["recording.file = '{host}.mcap'", "{side} and {utc}"]),
    ({}, '[node.recording]\nlive = "nowhere"\n', ["--live 'nowhere'", "HOST:PORT"]),
    ({}, "[node.recording]\nfifo_priority = 80\n", ["recording.fifo_priority = 80", "allowed 0 to 79",
                                                     "realtime.fifo_priority = 80"]),
    ({}, "[node.realtime]\nfifo_priority = 5\n[node.recording]\nfifo_priority = 5\n",
     ["recording.fifo_priority = 5", "allowed 0 to 4"]),
    ({"can_interface": "teleop_ipc"}, "", ["node.can_interface = 'teleop_ipc'", "allowed only with CAN buses"]),
    ({"can_channel_prefix": "x-"}, "", ["can_channel_prefix = 'x-'", "only with can_interface"]),
    ({"hardware": str(ROOT / "config/demo/hardware/master_io_board.toml")}, "",
     ["hardware.side = 'master' does not match node.side = 'slave'", "node.hardware = ", "master_io_board.toml: "]),
    ({"robot_config": str(ROOT / "config/master.toml")}, "", ["node.robot_config", "unknown key admittance"]),
    ({"robot_config": str(ROOT / "tests/models/iiwa_like7.toml")}, "", ["node.robot_config", "allowed: the same robot"]),
    ({"link": "missing.toml"}, "", ["missing.toml", "no such config file"]),
]


@pytest.mark.parametrize("node, extra, fragments", BAD, ids=[f[2][0][:40] for f in BAD])
def test_a_bad_node_file_names_key_value_and_what_is_allowed(tmp_path, node, extra, fragments):
    path = _write(tmp_path, node, extra=extra)
    with pytest.raises(ConfigError) as err:
        load_node_setup(path)
    text = str(err.value)
    assert str(path) in text or "--live" in text
    for fragment in fragments:
        assert fragment in text, text


@pytest.mark.parametrize("file", ["{side.foo}.mcap", "{side:>300}.mcap", "{utc.__class__}.mcap", "{side!r}.mcap",
                                  "{side[0]}.mcap", "{}.mcap", "{0}.mcap", "{host}.mcap", "x{.mcap", "x}.mcap"])
def test_the_recording_file_takes_the_bare_side_and_utc_placeholders_only(tmp_path, file):
    """node.recording.file is filled with str.format: an attribute, index, conversion or format spec would reach
    into the values ({utc.__class__} had recorded to "<class 'str'>.mcap") or past a file name's length."""
    path = _write(tmp_path, {}, extra=f"[node.recording]\nfile = {json.dumps(file)}\n")
    with pytest.raises(ConfigError) as err:
        load_node_setup(path)
    assert str(err.value) == (f"{path}: node.recording.file = {file!r}: allowed placeholders {{side}} and {{utc}} "
                              "only, as they are (no attribute, index, conversion or format spec)")


def test_a_recording_file_name_longer_than_a_file_name_may_be_is_refused(tmp_path):
    path = _write(tmp_path, {}, extra=f'[node.recording]\nfile = "{"a" * 240}-{{utc}}.mcap"\n')
    with pytest.raises(ConfigError, match=r"node\.recording\.file = 'a+'\.\.\.: 262 bytes once filled in; "
                                          r"allowed at most 255"):
        load_node_setup(path)


def test_literal_braces_and_both_placeholders_make_the_file_name(tmp_path):
    path = _write(tmp_path, {}, extra='[node.recording]\nfile = "{{run}}-{side}-{utc}.mcap"\n')
    assert load_node_setup(path, now=0.0).recording_path.name == "{run}-slave-19700101T000000Z.mcap"


@pytest.mark.parametrize("extra, key", [('[node.recording]\nfile = "x.txt"\n', "node.recording.file = 'x.txt'"),
                                        ("[node.realtime]\ncpus = [1, 1]\n", "node.realtime.cpus = [1, 1]")])
def test_a_nested_tables_error_names_its_key_once(tmp_path, extra, key):
    path = _write(tmp_path, {}, extra=extra)
    with pytest.raises(ConfigError) as err:
        load_node_setup(path)
    assert str(err.value).startswith(f"{path}: {key}: allowed"), str(err.value)


@pytest.mark.parametrize("side, other", [("master", "slave"), ("slave", "master")])
def test_a_hardware_file_of_the_other_side_is_refused_for_its_side(tmp_path, side, other):
    """The other side's hardware file, its robot config this side's (a file copied and half edited): refused for
    its hardware.side, not for a key of the robot config it was validated against."""
    text = (ROOT / f"config/demo/hardware/{side}_io_board.toml").read_text()
    hw = tmp_path / "hw.toml"
    hw.write_text(text.replace(f'side = "{side}"', f'side = "{other}"')
                  .replace(f'robot_config = "../../{side}.toml"', f'robot_config = "{ROOT}/config/{side}.toml"'))
    path = _write(tmp_path, {"hardware": "hw.toml"}, side=side)
    with pytest.raises(ConfigError) as err:
        load_node_setup(path)
    assert str(err.value) == (f"{path}: node.hardware = 'hw.toml': {hw}: hardware.side = {other!r} does not match "
                              f"node.side = {side!r}; allowed: a {side} hardware file")


def test_a_link_file_whose_peer_is_the_nodes_own_address_is_refused(tmp_path):
    link = tmp_path / "link.toml"
    link.write_text('[master]\nbind = "127.0.0.1:47310"\npeer = "127.0.0.1:47310"\n'
                    '[slave]\nbind = "127.0.0.1:47311"\npeer = "127.0.0.1:47310"\n')
    path = _write(tmp_path, {"link": "link.toml"}, side="master")
    with pytest.raises(ConfigError) as err:
        load_node_setup(path)
    assert str(err.value) == (f"{path}: node.link = 'link.toml': {link}: master.peer = '127.0.0.1:47310' reaches "
                              "master.bind = '127.0.0.1:47310': the master would send to itself; allowed: the other "
                              "side's address")


def test_an_unknown_table_is_refused(tmp_path):
    path = _write(tmp_path, {}, extra="[nodes]\nx = 1\n")
    with pytest.raises(ConfigError, match=r"unknown table \[nodes\]; a node file holds one \[node\] table"):
        load_node_setup(path)


@pytest.mark.parametrize("side", ["master", "slave"])
def test_the_node_command_exits_2_with_one_line_for_a_bad_file(tmp_path, capsys, side):
    path = _write(tmp_path, {"side": side, "overrun_fault_cycles": -3,
                             "hardware": str(ROOT / f"config/demo/hardware/{side}_io_board.toml")})
    assert cli.main([side, "--config", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "node.overrun_fault_cycles = -3" in err[0] and "allowed >= 1" in err[0]


@pytest.mark.parametrize("value", ["inf", "1e308", "nan", "0", "-2", "1.5e7"])
def test_the_duration_option_is_bounded_as_node_duration_s_before_anything_starts(tmp_path, capsys, value):
    """--duration as the file's node.duration_s: finite, > 0 and at most 1e7 s (inf had powered the arm, then
    overflowed the loop's cycle count)."""
    path = _write(tmp_path, {}, side="master")
    assert cli.main(["master", "--config", str(path), "--duration", value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"teleop master: error: --duration = {float(value)!r}: allowed a finite number > 0 and <= 1e+07"]


def test_the_node_command_refuses_the_other_sides_file(capsys):
    assert cli.main(["master", "--config", str(ROOT / "config/demo/node_slave.toml")]) == 2
    assert "node.side = 'slave', but this is `teleop master`" in capsys.readouterr().err


# ---- addresses a node cannot use: refused at start, before anything runs ----------------------------------------

def _node_on_link(tmp_path: Path, bind: str, side: str = "master") -> Path:
    other = "slave" if side == "master" else "master"
    (tmp_path / "link.toml").write_text(f'[{side}]\nbind = "{bind}"\npeer = "127.0.0.1:1"\n'
                                        f'[{other}]\nbind = "127.0.0.1:1"\npeer = "{bind}"\n')
    return _write(tmp_path, {"link": "link.toml"}, side=side)


def _nothing_started(tmp_path: Path) -> bool:
    """No recorder process left and no recording begun (the folder may be there: the command checks it can
    write into it first): the node stopped before its start-up."""
    import multiprocessing

    return multiprocessing.active_children() == [] and not list(tmp_path.rglob("*.mcap*"))


@pytest.mark.parametrize("side", ["master", "slave"])
def test_a_link_port_another_process_holds_is_one_error_naming_the_key_before_anything_starts(tmp_path, capsys,
                                                                                             side):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as held:
        held.bind(("127.0.0.1", 0))
        port = held.getsockname()[1]
        path = _node_on_link(tmp_path, f"127.0.0.1:{port}", side)
        assert cli.main([side, "--config", str(path), "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"teleop {side}: error: {tmp_path / 'link.toml'}: cannot receive on udp 127.0.0.1:{port} "
                   f"({side}.bind): Address already in use"]
    assert _nothing_started(tmp_path)


def test_a_link_address_not_of_this_host_is_one_error_naming_the_key(tmp_path, capsys):
    path = _node_on_link(tmp_path, "192.0.2.1:47110")  # TEST-NET-1: no interface of this host has it
    assert cli.main(["master", "--config", str(path), "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"teleop master: error: {tmp_path / 'link.toml'}: cannot receive on udp 192.0.2.1:47110 "
                   "(master.bind): Cannot assign requested address"]
    assert _nothing_started(tmp_path)


@pytest.mark.parametrize("from_file", [False, True], ids=["--live", "node.recording.live"])
def test_a_live_view_address_the_node_cannot_serve_on_is_one_error_before_anything_starts(tmp_path, capfd,
                                                                                          from_file):
    """As `teleop demo --live`: checked in the node's process before its recorder, which serves it, is forked; the
    error names the option or the key (the recorder's own traceback and a second line had followed)."""
    import socket

    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        live = f"127.0.0.1:{held.getsockname()[1]}"
        extra = f'[node.recording]\nlive = "{live}"\n' if from_file else ""
        path = _write(tmp_path, {}, side="master", extra=extra)
        args = [] if from_file else ["--live", live]
        assert cli.main(["master", "--config", str(path), "--duration", "1", *args]) == 2
    what = f"{path}: node.recording.live = {live!r}" if from_file else f"--live {live!r}"
    err = capfd.readouterr().err.strip().splitlines()
    assert err == [f"teleop master: error: {what}: cannot serve on 127.0.0.1, port {live.split(':')[1]}: Address "
                   "already in use"], err
    assert _nothing_started(tmp_path)


def test_a_live_view_address_not_of_this_host_is_one_error(tmp_path, capfd):
    path = _write(tmp_path, {}, side="master")
    assert cli.main(["master", "--config", str(path), "--duration", "1", "--live", "192.0.2.1:8765"]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert err == ["teleop master: error: --live '192.0.2.1:8765': cannot serve on 192.0.2.1, port 8765: Cannot "
                   "assign requested address"], err
    assert _nothing_started(tmp_path)


def test_config_check_accepts_a_node_file_and_describes_its_keys(capsys):
    assert cli.main(["config", "check", "node", str(ROOT / "config/demo/node_master.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["valid"] and out["node_side"] == "master" and out["joints"] == 10 and out["transport"] == "io_board"
    assert cli.main(["config", "describe", "node", "--json"]) == 0
    keys = {k["key"] for k in json.loads(capsys.readouterr().out)["keys"]}
    assert {"side", "hardware", "link", "engage", "duration_s", "overrun_fault_cycles", "realtime.fifo_priority",
            "recording.black_box_cycles", "recording.live"} <= keys
