"""The [hardware] section: the shipped files load; every bad key or value is refused naming it."""

import copy
import tomllib
from pathlib import Path

import pytest

from teleop.drivers.bus_load import bus_loads
from teleop.drivers.hardware_config import MAX_BUS_LOAD, load_hardware_config
from teleop.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
HW = ROOT / "config" / "hardware"
FILES = sorted(HW.glob("*.toml"))


def _table(name: str) -> dict:
    with (HW / name).open("rb") as f:
        return tomllib.load(f)


def _load(name: str, edit) -> None:
    t = copy.deepcopy(_table(name))
    edit(t["hardware"])
    return load_hardware_config(HW / name, t)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_shipped_hardware_files_load(path):
    cfg = load_hardware_config(path)
    assert cfg.n_joints == (10 if cfg.side == "master" else 7)
    if cfg.transport == "can":
        assert [d.joint for d in cfg.drives()] == [j.name for j in cfg.joints]
        assert all(b.load_worst <= MAX_BUS_LOAD for b in bus_loads(cfg))


def test_the_slave_needs_three_buses_and_the_master_four():
    assert len(load_hardware_config(HW / "slave_can.toml").buses) == 3
    assert len(load_hardware_config(HW / "master_can.toml").buses) == 4


def test_a_node_id_collision_names_both_devices():
    def edit(hw):
        jr3 = next(d for d in hw["devices"] if d["role"] == "jr3")
        jr3["bus"], jr3["node_id"] = "can0", 2
    with pytest.raises(ConfigError) as e:
        _load("slave_can.toml", edit)
    msg = str(e.value)
    assert "slave_can.toml" in msg and "drive_shoulder_2" in msg and "'jr3'" in msg and "node id 2" in msg


def test_an_overloaded_bus_is_refused_with_the_load_of_every_bus():
    def edit(hw):
        for d in hw["devices"]:
            if d["name"] == "drive_shoulder_3":
                continue
            if d["bus"] == "can1":
                d["bus"], d["node_id"] = "can0", d["node_id"] + 10
    with pytest.raises(ConfigError) as e:
        _load("slave_can.toml", edit)
    msg = str(e.value)
    assert "'can0'" in msg and "allowed <= 70 %" in msg
    for bus in ("can0", "can1", "can2"):
        assert f"{bus} " in msg and " %" in msg


@pytest.mark.parametrize("edit,key,allowed", [
    (lambda hw: hw.update(transport="ethercat"), "hardware.transport = 'ethercat'", "'can', 'io_board'"),
    (lambda hw: hw["devices"][0].update(node_id=127), "hardware.devices[0].node_id = 127", "<= 126"),
    (lambda hw: hw["devices"][0].update(node_id=0), "hardware.devices[0].node_id = 0", ">= 1"),
    (lambda hw: hw["devices"][0].update(bus="can9"), "hardware.devices[0].bus = 'can9'", "'can0', 'can1', 'can2'"),
    (lambda hw: hw["devices"][0].update(joint="knee"), "hardware.devices[0].joint = 'knee'", "shoulder_1"),
    (lambda hw: hw["devices"][0].pop("rated_torque_nm"), "rated_torque_nm", "a drive needs"),
    (lambda hw: hw["devices"][-1].update(joint="elbow"), "joint = 'elbow'", "drives only"),
    (lambda hw: hw["buses"][0].update(bitrate=2_000_000), "hardware.buses[0].bitrate = 2000000", "<= 1e+06"),
    (lambda hw: hw["buses"][1].update(channel="can0"), "buses[1].channel = 'can0'", "'can0' is on it too"),
    (lambda hw: hw.update(colour="red"), "unknown key hardware.colour", "allowed keys"),
    (lambda hw: hw["devices"].pop(0), "no drive for joint(s) ['shoulder_1']", "needs one"),
    (lambda hw: hw.update(host_heartbeat_timeout_ms=10), "host_heartbeat_timeout_ms = 10", "allowed >"),
    (lambda hw: hw["jr3"].update(tool_com_m=[0, 0]), "hardware.jr3.tool_com_m", "2 elements found, 3 wanted"),
    (lambda hw: hw["jr3"].update(calibration_matrix=[[1.0] * 6] * 5), "calibration_matrix", "5 elements found, 6 wanted"),
    (lambda hw: hw.update(faults=[{"kind": "meltdown"}]), "hardware.faults[0].kind = 'meltdown'", "'amplifier_fault'"),
    (lambda hw: hw.update(faults=[{"kind": "frame_loss"}]), "rate: missing", "> 0 and <= 1"),
    (lambda hw: hw.update(faults=[{"kind": "encoder_jump", "target": "knee"}]), "faults[0].target = 'knee'", "elbow"),
    (lambda hw: hw.update(faults=[{"kind": "datagram_loss", "rate": 0.1}]), "datagram_loss", "not possible"),
    (lambda hw: hw.update(faults=[{"kind": "amplifier_fault", "target": "camera_yaw"}]), "faults[0].target = "
     "'camera_yaw'", "or the camera head's drives ['camera_pan', 'camera_tilt', 'camera_roll']"),
    (lambda hw: hw.update(faults=[{"kind": "heartbeat_loss", "target": "camera_zoom"}]), "faults[0].target = "
     "'camera_zoom'", "'drive_shoulder_1'"),
    (lambda hw: hw.update(calibration={"encoder_direction": [1, -1]}), "encoder_direction = [1, -1]", "7 values"),
])
def test_bad_can_values_are_named_with_what_is_allowed(edit, key, allowed):
    with pytest.raises(ConfigError) as e:
        _load("slave_can.toml", edit)
    msg = str(e.value)
    assert "slave_can.toml" in msg and key in msg and allowed in msg, msg


@pytest.mark.parametrize("edit,key,allowed", [
    (lambda hw: hw["io_board"].update(port=70000), "hardware.io_board.port = 70000", "<= 65535"),
    (lambda hw: hw["io_board"].update(encoder_channel=[0, 1]), "io_board.encoder_channel = [0, 1]", "7 channels"),
    (lambda hw: hw["io_board"].update(amplifier_channel=[0, 1, 2, 3, 4, 5, 5]), "amplifier_channel", "channel 5 used by two"),
    (lambda hw: hw["io_board"].update(n_encoder_channels=4), "n_encoder_channels = 4", ">= 7"),
    (lambda hw: hw.pop("io_board"), "io_board: missing", "[hardware.io_board]"),
    (lambda hw: hw.update(faults=[{"kind": "bus_silence"}]), "bus_silence", "not possible"),
])
def test_bad_io_board_values_are_named_with_what_is_allowed(edit, key, allowed):
    with pytest.raises(ConfigError) as e:
        _load("slave_io_board.toml", edit)
    msg = str(e.value)
    assert key in msg and allowed in msg, msg


def test_a_missing_or_wrong_robot_config_is_named(tmp_path):
    t = _table("slave_io_board.toml")
    t["hardware"]["robot_config"] = "nowhere.toml"
    with pytest.raises(ConfigError, match="nowhere.toml: no such config file"):
        load_hardware_config(HW / "slave_io_board.toml", t)
    t["hardware"]["side"] = "both"
    with pytest.raises(ConfigError, match="hardware.side = 'both': allowed 'master', 'slave'"):
        load_hardware_config(HW / "slave_io_board.toml", t)


def test_a_file_without_the_hardware_table_is_refused(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text("[robot]\n")
    with pytest.raises(ConfigError, match=r"unknown table \[robot\]"):
        load_hardware_config(p)


def test_config_describe_hardware_lists_every_key_of_a_hardware_file(capsys):
    from teleop.rt import cli

    assert cli.main(["config", "describe", "hardware"]) == 0
    keys = {line.split()[0] for line in capsys.readouterr().out.splitlines()}
    for path in FILES:
        hw = _table(path.name)["hardware"]
        for k, v in hw.items():
            if isinstance(v, dict):
                assert {f"{k}.{kk}" for kk in v} <= keys, k
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                assert {f"{k}[].{kk}" for item in v for kk in item} <= keys, k
            else:
                assert k in keys
    assert not any(k.startswith("joints") for k in keys)


@pytest.mark.parametrize("name", ["slave_can.toml", "slave_io_board.toml"])
def test_the_camera_heads_drives_may_be_a_faults_target(name):
    faults = [{"kind": "amplifier_fault", "target": "camera_tilt"}, {"kind": "heartbeat_loss", "target": "camera_pan"}]
    hw = _load(name, lambda hw: hw.update(faults=faults))
    assert [f.target for f in hw.faults] == ["camera_tilt", "camera_pan"]
    assert hw.camera_head.drive_names() == ("camera_pan", "camera_tilt", "camera_roll")


@pytest.mark.parametrize("name", ["slave_can.toml", "slave_io_board.toml"])
def test_a_simulations_can_interface_moves_the_camera_heads_bus_too(name):
    from teleop.drivers.hardware_config import with_can_buses

    hw = with_can_buses(load_hardware_config(HW / name), "teleop_ipc", "run7-")
    assert (hw.camera_head.interface, hw.camera_head.channel) == ("teleop_ipc", "run7-camera_head")
    assert all((b.interface, b.channel) == ("teleop_ipc", f"run7-{b.name}") for b in hw.buses)
    assert hw.camera_head.node_id == load_hardware_config(HW / name).camera_head.node_id
