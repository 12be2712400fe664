"""The HAL's commands: diag busload, sim-hw's refusals, bench hal's one JSON object."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from teleop.rt import cli

ROOT = Path(__file__).resolve().parents[1]
HW = ROOT / "config" / "hardware"


def test_diag_busload_json_lists_every_bus(capsys):
    assert cli.main(["diag", "busload", "--config", str(HW / "master_can.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [b["name"] for b in out["buses"]] == ["can0", "can1", "can2", "can3"]
    for b in out["buses"]:
        assert set(b) >= {"name", "load_worst", "load_best", "frames_per_s", "devices"}
        assert 0 < b["load_best"] < b["load_worst"] <= 0.7
    assert out["max_load"] == max(b["load_worst"] for b in out["buses"])
    assert sum(len(b["devices"]) for b in out["buses"]) == 11  # 10 drives + the JR3


def test_diag_busload_human_readable(capsys):
    assert cli.main(["diag", "busload", "--config", str(HW / "slave_can.toml")]) == 0
    out = capsys.readouterr().out
    assert "can2" in out and "drive_wrist_3, jr3" in out and "max worst-case load 69.2 %" in out


def test_diag_busload_refuses_an_overloaded_file_with_exit_2(tmp_path, capsys):
    text = (HW / "slave_can.toml").read_text().replace('bus = "can1"', 'bus = "can0"').replace(
        'robot_config = "../slave.toml"', f'robot_config = "{ROOT / "config" / "slave.toml"}"')
    text = text.replace('name = "drive_elbow"\nbus = "can0"\nnode_id = 1', 'name = "drive_elbow"\nbus = "can0"\nnode_id = 11')
    text = text.replace('name = "drive_wrist_1"\nbus = "can0"\nnode_id = 2', 'name = "drive_wrist_1"\nbus = "can0"\nnode_id = 12')
    text = text.replace('name = "drive_wrist_2"\nbus = "can0"\nnode_id = 3', 'name = "drive_wrist_2"\nbus = "can0"\nnode_id = 13')
    p = tmp_path / "hw.toml"
    p.write_text(text)
    assert cli.main(["diag", "busload", "--config", str(p), "--json"]) == 2
    err = capsys.readouterr().err
    assert "would carry" in err and "can0" in err and "can1" in err and "can2" in err


def test_diag_busload_of_an_io_board_side_has_no_bus(capsys):
    assert cli.main(["diag", "busload", "--config", str(HW / "slave_io_board.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["buses"] == [] and out["max_load"] == 0.0


@pytest.mark.parametrize("argv,words", [
    (["sim-hw", "master", "--config", str(HW / "slave_io_board.toml")], "hardware.side = 'slave'"),
    (["sim-hw", "slave", "--config", str(HW / "slave_io_board.toml"), "--fault", "meltdown"], "'meltdown'"),
    (["sim-hw", "slave", "--config", str(HW / "slave_io_board.toml"), "--fault", "encoder_jump,target"], "key=value"),
    (["sim-hw", "slave", "--config", str(HW / "slave_io_board.toml"), "--fault", "crc_corrupt,rate=x"], "rate = 'x'"),
    (["sim-hw", "slave", "--config", str(HW / "slave_io_board.toml"), "--rt-priority", "120"], "allowed 1..99"),
    (["sim-hw", "slave", "--config", str(HW / "slave_can.toml"), "--board-port", "5000"], "no [hardware.io_board]"),
])
def test_sim_hw_refuses_bad_options_with_exit_2(capsys, argv, words):
    assert cli.main(argv) == 2
    assert words in capsys.readouterr().err


@pytest.mark.parametrize("option, value, words", [
    ("--duration", "inf", "--duration = inf: allowed a number of seconds > 0 and <= 1e+07"),
    ("--duration", "1e308", "--duration = 1e+308: allowed a number of seconds > 0 and <= 1e+07"),
    ("--duration", "2e7", "--duration = 20000000.0: allowed a number of seconds > 0 and <= 1e+07"),
    ("--duration", "nan", "--duration = nan: allowed"),
    ("--seed", "-1", "--seed = -1: allowed an integer >= 0"),
    ("--board-port", "70000", "--board-port = 70000: allowed >= 1 and <= 65535"),
    ("--board-port", "-1", "--board-port = -1: allowed >= 1 and <= 65535"),
])
def test_sim_hw_refuses_an_option_out_of_range_naming_the_option_not_the_file(capsys, option, value, words):
    """A duration the loop cannot count to, a seed numpy refuses and a port no socket has are said of the option
    given (not of the hardware file it would have overridden), before any file is read."""
    assert cli.main(["sim-hw", "master", "--config", str(HW / "master_io_board.toml"), option, value]) == 2
    err = capsys.readouterr().err
    assert words in err and "hardware.io_board.port" not in err and str(HW) not in err
    assert len(err.strip().splitlines()) == 1


def _slave_can_on(tmp_path, interface: str) -> Path:
    """config/hardware/slave_can.toml with every bus on `interface` (its robot config found from anywhere)."""
    text = (HW / "slave_can.toml").read_text().replace('interface = "socketcan"', f'interface = "{interface}"')
    path = tmp_path / "slave_virtual.toml"
    robot = ROOT / "config" / "slave.toml"
    path.write_text(text.replace('robot_config = "../slave.toml"', f'robot_config = "{robot}"'))
    return path


def test_sim_hw_refuses_pythoncans_in_process_virtual_bus_and_names_the_buses_that_reach_a_node(tmp_path, capsys):
    """python-can's `virtual` bus exists only inside the process that opens it: a node, another process, could
    never reach a simulator on it. Refused whether the option or the file puts the buses there, nothing opened."""
    assert cli.main(["sim-hw", "slave", "--config", str(HW / "slave_can.toml"), "--can-interface", "virtual",
                     "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "--can-interface virtual: python-can's virtual bus reaches only the process that opens it" in err
    assert "teleop_ipc" in err and "not properly shut down" not in err and len(err.strip().splitlines()) == 1
    path = _slave_can_on(tmp_path, "virtual")
    assert cli.main(["sim-hw", "slave", "--config", str(path), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{path}: hardware.buses[0].interface = 'virtual': python-can's virtual bus" in err and "teleop_ipc" in err


def test_sim_hw_serves_until_sigterm_and_says_when_ready(tmp_path):
    from teleop.rt.sim_hw_child import SimHwChild
    from hil_rigs import free_udp_port

    child = SimHwChild("slave", HW / "slave_io_board.toml", ("--board-port", str(free_udp_port()),
                                                              "--without-camera-head"), cwd=ROOT)
    try:
        assert child.ready["ready"] is True and child.ready["joints"] == 7
        assert "I/O board on udp 127.0.0.1:" in child.ready["serving"]
    finally:
        assert child.close() == 0
    assert "stopped after" in child.stderr_text


def test_bench_hal_prints_one_json_object_per_backend():
    out = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "bench", "hal", "--backend", "io_board",
                          "--cycles", "1000", "--no-rt", "--json"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    for key in ("slave_read_write_us_p50", "slave_read_write_us_p99", "master_read_write_us_p50",
                "master_read_write_us_p99", "slave_read_write_busy_us_p50", "master_read_write_busy_us_p99",
                "wake_floor_us_p50", "wake_floor_busy_us_p99"):
        assert r[key] > 0
    for side in ("slave", "master"):  # the net figure is the gross median less the bare socket work's
        assert r[f"{side}_read_write_net_us_p50"] == pytest.approx(
            r[f"{side}_read_write_us_p50"] - r["wake_floor_us_p50"], abs=0.11)
    assert r["budget_figure"].startswith("<side>_read_write_us_p50/p99")
    # a command each cycle and at most one state back (fewer where a simulator starved by a loaded machine falls
    # behind without real-time scheduling)
    assert r["backend"] == "io_board" and 1.0 < r["frames_per_cycle"] <= 2.01


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs 2 CPUs: the devices off the host loop's")
def test_bench_hal_starts_the_simulator_off_the_host_loops_cpu():
    from teleop.rt import bench_hal

    before = os.sched_getaffinity(0)
    backend = bench_hal.start_backend(bench_hal._BoardBackend, "slave", ROOT / "config" / "hardware")
    try:
        assert os.sched_getaffinity(0) == before  # this process gets its CPUs back
        devices = os.sched_getaffinity(backend.child.proc.pid)
        assert devices == set(sorted(before)[:-1]) and max(before) not in devices
    finally:
        backend.close()
