"""The scenario's world in the real-time device simulators (`teleop sim-hw --scenario`), on a virtual clock:
PlantRobotIO stepped with integer-nanosecond times by the test, no sleeping."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from teleop.drivers.hardware_config import load_hardware_config
from teleop.rt import sim_hw_scenario
from teleop.rt.cli import main
from teleop.rt.config import DEFAULT_SIM_CONFIG, DEFAULT_SLAVE_CONFIG, SHIPPED_CONFIG_DIR
from teleop.rt.sim_hw_runner import side_model_and_home
from teleop.sim_hw import ground_truth
from teleop.sim_hw.plant_io import PlantRobotIO
from teleop.sim_hw.scenarios import SCENARIOS, SPONGE_OFFSET_M, exploration

from hil_rigs import free_udp_port

HW = SHIPPED_CONFIG_DIR / "hardware"
PERIOD_NS = 1_000_000


def side(name: str):
    path = HW / f"{name}_io_board.toml"
    hw = load_hardware_config(path)
    model, q0 = side_model_and_home(hw, path)
    return hw, model, q0


def gravity_current_a(model, q) -> np.ndarray:
    """The motor currents [A] that carry the arm's weight at q (what a node holding still commands)."""
    tau = pin.computeGeneralizedGravity(model.model, model.model.createData(), np.asarray(q, dtype=float))
    return tau / model.limits.torque_per_amp_nm


def run_periods(io: PlantRobotIO, t_ns: int, n: int, current_a, enabled) -> int:
    for _ in range(n):
        io.apply(current_a, enabled)
        t_ns += PERIOD_NS
        io.step(t_ns)
    return t_ns


@pytest.fixture(scope="module")
def sim():
    return sim_hw_scenario.load_sim(DEFAULT_SIM_CONFIG)


def test_the_operators_clock_starts_when_every_amplifier_is_enabled_and_the_intent_starts_at_the_handle(sim):
    hw, model, q0 = side("master")
    scenario = exploration()
    world = sim_hw_scenario.master_world(scenario, sim, DEFAULT_SLAVE_CONFIG, model, q0, PERIOD_NS)
    io = PlantRobotIO(hw, model, q0, world=world)
    t = 5_000_000_000  # any monotonic time: the scenario's clock is relative to the power-on
    io.step(t)
    off, on = np.zeros(hw.n_joints, bool), np.ones(hw.n_joints, bool)
    t = run_periods(io, t, 50, np.zeros(hw.n_joints), off)
    some = off.copy()
    some[0] = True
    t = run_periods(io, t, 10, np.zeros(hw.n_joints), some)  # one amplifier on is not a powered robot
    power_on_ns = t
    t = run_periods(io, t, 200, gravity_current_a(model, io.q_rad), on)
    truth = world.truth.arrays()
    clock = truth["scenario_t_s"]
    assert len(clock) == world.truth.rows == 260
    assert np.all(clock[:60] == 0.0)
    assert world.start_ns == power_on_ns
    np.testing.assert_allclose(clock[60:], (truth["t_ns"][60:] - power_on_ns) * 1e-9, atol=1e-12)
    np.testing.assert_allclose(np.diff(truth["t_ns"]), PERIOD_NS)
    # the intent begins at the handle's start pose (offset zero) and holds it through the first second
    from teleop.controllers.vishard10_kinematics import ViSHaRD10Kinematics

    p_handle0 = ViSHaRD10Kinematics(model).split(q0)[0]
    np.testing.assert_allclose(truth["hand_intent_p_m"], np.tile(p_handle0, (260, 1)), atol=1e-12)
    # later it is the scenario's slave-frame offset through the inverse of the shipped clutch (identity, scale 1)
    sx, sy, sz = SPONGE_OFFSET_M
    np.testing.assert_allclose(world.operator.intent(2.5)[0], p_handle0 + (sx, sy, sz + 0.01), atol=1e-12)
    # the hand is on the handle: it holds it against the fall of the unpowered arm, then steadies it
    assert np.linalg.norm(truth["hand_wrench"][:60, :3], axis=1).max() > 1.0
    assert np.isfinite(truth["hand_wrench"]).all()


def test_the_master_jr3_measures_the_hand_on_top_of_the_handles_weight(sim):
    hw, model, q0 = side("master")
    scenario = SCENARIOS["free-space"]
    world = sim_hw_scenario.master_world(scenario, sim, DEFAULT_SLAVE_CONFIG, model, q0, PERIOD_NS)
    with_hand = PlantRobotIO(hw, model, q0, world=world, seed=3)
    alone = PlantRobotIO(hw, model, q0, seed=3)
    t = 0
    for io in (with_hand, alone):
        io.step(t)
    # the drives push the handle away from where the hand holds it: the hand resists
    current = gravity_current_a(model, q0) + np.random.default_rng(1).normal(0.0, 1.0, hw.n_joints)
    on = np.ones(hw.n_joints, bool)
    for _ in range(100):
        t += PERIOD_NS
        for io in (with_hand, alone):
            io.apply(current, on)
            io.step(t)
    hand = world.hand.wrench_world
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, with_hand.q_rad)
    R_world_sensor = data.oMf[model.frame_id("sensor")].rotation
    # same seed, same noise: the difference of the two sensors is the hand's force in the sensor frame (the two
    # plants move a little apart, so the weight differs by its rotation only, far below the hand's few newtons)
    f_difference = R_world_sensor @ (with_hand.jr3.read().wrench[:3] - alone.jr3.read().wrench[:3])
    assert np.linalg.norm(hand[:3]) > 0.5
    np.testing.assert_allclose(f_difference, hand[:3], atol=0.05 * np.linalg.norm(hand[:3]) + 0.05)


def slave_in_sponge(sim, depth_m: float):
    """A slave io whose tool tip starts depth_m inside the exploration scenario's sponge."""
    hw, model, q0 = side("slave")
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, q0)
    p_tip = data.oMf[model.frame_id("tool")].translation.copy()
    scenario = replace(exploration(), objects=("sponge",))
    sx, sy, sz = SPONGE_OFFSET_M
    # place the sponge as if the tool had started above it, so that its top is depth_m above the tip now
    p_start = p_tip - np.array((sx, sy, sz)) + (0.0, 0.0, depth_m)
    from teleop.rt.lockstep import build_environment
    from teleop.sim_hw.scenario_side import EnvironmentWorld

    world = EnvironmentWorld(build_environment(scenario, sim, p_start), model, q0, PERIOD_NS)
    return hw, model, q0, PlantRobotIO(hw, model, q0, world=world, seed=5), world


def test_the_objects_push_on_the_tool_and_the_slave_jr3_measures_the_true_wrench_on_top_of_the_tools_weight(sim):
    hw, model, q0, io, world = slave_in_sponge(sim, depth_m=0.01)
    alone = PlantRobotIO(hw, model, q0, seed=5)
    current = gravity_current_a(model, q0)
    on = np.ones(hw.n_joints, bool)
    t = 0
    for x in (io, alone):
        x.step(t)
    for _ in range(40):
        t += PERIOD_NS
        for x in (io, alone):
            x.apply(current, on)
            x.step(t)
    truth = world.truth.arrays()
    assert truth["in_contact"].all()
    f_true = truth["wrench_true"][-1, :3]
    assert f_true[2] < -1.0  # the tool presses down into the sponge (tool on environment)
    assert np.linalg.norm(f_true[:2]) < 0.2 * abs(f_true[2])
    # the sponge pushes the tool up: it rises against the arm that only carries its weight
    assert truth["p_tool_m"][-1, 2] > truth["p_tool_m"][0, 2]
    f_measured = np.linalg.norm(io.jr3.read().wrench[:3] - alone.jr3.read().wrench[:3])
    np.testing.assert_allclose(f_measured, np.linalg.norm(f_true), rtol=0.1)


def test_out_of_reach_of_every_object_the_slave_world_changes_nothing(sim):
    """Free space through the world is the plant without one, bit for bit: the broad phase skips the objects."""
    hw, model, q0 = side("slave")
    world = sim_hw_scenario.slave_world(SCENARIOS["free-space"], sim, model, q0, PERIOD_NS)
    a, b = PlantRobotIO(hw, model, q0, world=world, seed=2), PlantRobotIO(hw, model, q0, seed=2)
    rng = np.random.default_rng(0)
    t = 0
    for x in (a, b):
        x.step(t)
    on = np.ones(hw.n_joints, bool)
    for _ in range(50):
        current = gravity_current_a(model, a.q_rad) + rng.normal(0.0, 0.05, hw.n_joints)
        t += PERIOD_NS
        for x in (a, b):
            x.apply(current, on)
            x.step(t)
    np.testing.assert_array_equal(a.encoder_counts(), b.encoder_counts())
    np.testing.assert_array_equal(a.jr3_sample()[0], b.jr3_sample()[0])
    assert not world.truth.arrays()["in_contact"].any()


def test_ground_truth_round_trips_through_its_file_across_blocks(tmp_path, monkeypatch):
    monkeypatch.setattr(ground_truth, "BLOCK_ROWS", 7)
    log = ground_truth.GroundTruthLog({"a": 1, "b": 3})
    rows = np.arange(20 * 4, dtype=float).reshape(20, 4)
    for i, r in enumerate(rows):
        log.append(1000 * i, r)
    back = ground_truth.load(log.save(tmp_path / "t.npz"))
    assert set(back) == {"t_ns", "a", "b"}
    np.testing.assert_array_equal(back["t_ns"], 1000 * np.arange(20))
    assert back["t_ns"].dtype == np.int64
    np.testing.assert_array_equal(back["a"], rows[:, 0])
    np.testing.assert_array_equal(back["b"], rows[:, 1:])


@pytest.mark.parametrize("argv, named", [
    (["--scenario", "sponge-only"], "--scenario 'sponge-only'"),
    (["--truth", "x.npz"], "--truth x.npz: needs --scenario"),
])
def test_bad_scenario_options_are_usage_errors_naming_the_option(argv, named, capsys):
    code = main(["sim-hw", "slave", "--config", str(HW / "slave_io_board.toml"), "--duration", "0.1", *argv])
    assert code == 2
    assert named in capsys.readouterr().err


@pytest.mark.parametrize("side", ["master", "slave"])
def test_a_sim_file_that_is_not_there_is_refused_not_replaced_by_the_defaults(side, tmp_path, capsys, monkeypatch):
    """A mistyped --sim would otherwise run the default world instead of the one asked for."""
    argv = ["sim-hw", side, "--config", str(HW / f"{side}_io_board.toml"), "--scenario", "exploration",
            "--duration", "0.1"]
    missing = tmp_path / "nonexist.toml"
    assert main([*argv, "--sim", str(missing)]) == 2
    assert f"--sim {missing}: no such config file" in capsys.readouterr().err
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--sim", "nonexist.toml"]) == 2  # a relative path: with the full path looked for
    assert f"--sim nonexist.toml: no such config file (looked for {missing})" in capsys.readouterr().err


def test_the_truth_must_be_an_npz_file_and_never_one_of_the_runs_input_files(tmp_path, capsys):
    """--truth replaces its file at the end: a config given by mistake (the --config file itself) would be lost."""
    victim = tmp_path / "victim.toml"
    victim.write_text("mine")
    argv = ["sim-hw", "master", "--config", str(HW / "master_io_board.toml"), "--scenario", "free-space",
            "--duration", "0.1"]
    assert main([*argv, "--truth", str(victim)]) == 2
    assert f"--truth '{victim}': allowed a file name ending in .npz" in capsys.readouterr().err
    assert victim.read_text() == "mine"
    hw_npz = tmp_path / "hardware.npz"  # a hardware file of any name, given as its own truth
    hw_npz.write_text((HW / "master_io_board.toml").read_text().replace(
        'robot_config = "../master.toml"', f'robot_config = "{HW.parent / "master.toml"}"'))
    before = hw_npz.read_bytes()
    code = main(["sim-hw", "master", "--config", str(hw_npz), "--scenario", "free-space", "--duration", "0.1",
                 "--truth", str(tmp_path / "." / "hardware.npz")])
    err = capsys.readouterr().err
    assert code == 2 and "--truth " in err and "is --config" in err and "which this run reads" in err
    assert hw_npz.read_bytes() == before


@pytest.mark.parametrize("truth, words", [
    ("{tmp}/" + "a" * 300 + ".npz", "cannot be created (File name too long)"),
    ("{tmp}/a_file/truth.npz", "its folder {tmp}/a_file is a file, not a folder"),
    ("/proc/truth.npz", "--truth /proc/truth.npz: cannot be created"),  # root writes anywhere access() looks
])
def test_a_truth_that_cannot_be_created_is_said_before_the_run(tmp_path, capsys, truth, words):
    if truth.startswith("/proc") and not os.path.isdir("/proc/self"):
        pytest.skip("no /proc here")
    (tmp_path / "a_file").write_text("x")
    truth, words = truth.format(tmp=tmp_path), words.format(tmp=tmp_path)
    code = main(["sim-hw", "slave", "--config", str(HW / "slave_io_board.toml"), "--without-camera-head",
                 "--board-port", str(free_udp_port()), "--scenario", "free-space", "--duration", "0.1",
                 "--truth", truth])
    captured = capsys.readouterr()
    assert code == 2 and "ready" not in captured.out  # refused before it served
    assert words in captured.err and "--truth" in captured.err and len(captured.err.strip().splitlines()) == 1


def test_a_truth_that_cannot_be_written_at_the_end_is_one_error_line_and_exit_1(tmp_path, capsys, monkeypatch):
    """What only the write can find (a full disk): one line naming --truth and the system's reason, no traceback."""
    def full_disk(self, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(ground_truth.GroundTruthLog, "save", full_disk)
    truth = tmp_path / "truth.npz"
    code = main(["sim-hw", "slave", "--config", str(HW / "slave_io_board.toml"), "--without-camera-head",
                 "--board-port", str(free_udp_port()), "--scenario", "free-space", "--duration", "0.2",
                 "--truth", str(truth)])
    err = capsys.readouterr().err
    assert code == 1
    assert f"teleop sim-hw: error: --truth {truth}: cannot write the ground truth (No space left on device)" in err
    assert "Traceback" not in err and "rows to" not in err


def test_sim_hw_process_with_a_scenario_writes_its_ground_truth(tmp_path):
    truth = tmp_path / "truth_slave.npz"
    proc = subprocess.run(
        [sys.executable, "-m", "teleop.rt.cli", "sim-hw", "slave", "--config", str(HW / "slave_io_board.toml"),
         "--board-port", str(free_udp_port()), "--without-camera-head", "--scenario", "exploration", "--duration",
         "0.5", "--truth",
         str(truth), "--json"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    ready = json.loads(proc.stdout.splitlines()[0])
    assert ready["scenario"] == "exploration" and ready["side"] == "slave"
    data = ground_truth.load(truth)
    assert set(data) == {"t_ns", *ground_truth.SLAVE_TRUTH}
    n = len(data["t_ns"])
    assert 100 < n <= 500  # one row per plant period of the half second (a loaded machine catches up or skips)
    assert np.all(np.diff(data["t_ns"]) > 0)
    # no node powers the arm: it rests where it started (parked on its gravity currents), nothing touches the tool
    np.testing.assert_allclose(data["p_tool_m"], np.tile(data["p_tool_m"][0], (n, 1)), atol=1e-3)
    assert not data["in_contact"].any()
