"""Runs that fault or die: a side whose core refuses its input (a joint past its limit) goes to its safe state and
the run goes on, with the same one line in one and two processes (side, time, and the cause: joint, value,
limit), the whole recording, plots and report, and a non-zero exit code; a simulated device that cannot go on ends
the run there, keeping the cycles before; a scenario that does not fit the arm is refused before it runs."""

import json
import re
from pathlib import Path

import pytest

from teleop.errors import RunAborted, SimulationError
from teleop.rt import cli
from teleop.rt.config import load_master_config, load_slave_config, read_toml
from teleop.rt.recording import read_summary
from teleop.schema import build
from teleop.rt.lockstep import LockstepSimulation
from teleop.rt.lockstep_parallel import run_parallel
from teleop.sim_hw.reachability import first_unreachable
from teleop.sim_hw.scenarios import SCENARIOS, Scenario, Waypoint, free_space
from teleop.sim_hw.sim_config import SimConfig

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "tests" / "models"
SHIPPED_SLAVE = ROOT / "config" / "slave.toml"
MASTER = load_master_config(ROOT / "config" / "master.toml")
SIM = build(SimConfig, read_toml(ROOT / "config" / "sim.toml"), "config/sim.toml")
ONE_LINE = re.compile(r"teleop sim: error: slave faulted at t = ([0-9.]+) s and held its safe state: q of joint "
                      r"shoulder_2 = ([0-9.]+) outside \[-2, 0\.7\] \(tolerance 0\.05\); the run is in (.+)/$")


def weak_shoulder_config(tmp_path) -> Path:
    """The shipped slave with shoulder_2's torque limited to 5 N m and its range cut just above home: the drive
    cannot hold the arm against gravity, so the shoulder sags past its limit within a fraction of a second."""
    text = SHIPPED_SLAVE.read_text().replace('"package://teleop/models/slave_srs7.urdf"',
                                            f'"{ROOT / "teleop/models/slave_srs7.urdf"}"')
    start = text.index('name = "shoulder_2"')
    end = text.index("[[robot.joints]]", start)
    block = text[start:end].replace("torque_limit_nm = 110.0", "torque_limit_nm = 5.0")
    block = block.replace("position_max_rad = 2.0", "position_max_rad = 0.7")
    path = tmp_path / "weak.toml"
    path.write_text(text[:start] + block + text[end:])
    return path


@pytest.fixture(scope="module")
def aborted_runs(tmp_path_factory):
    """The same failing run (with 5 % packet loss), once per process count: (exit code, stdout, stderr, out dir)."""
    import contextlib
    import io

    tmp = tmp_path_factory.mktemp("aborted")
    slave = weak_shoulder_config(tmp)
    runs = {}
    for processes in (1, 2):
        out = tmp / f"p{processes}"
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = cli.main(["sim", "free-space", "--duration", "1.0", "--processes", str(processes), "--json",
                             "--slave", str(slave), "--out", str(out), "--set", "link.loss_probability=0.05"])
        runs[processes] = (code, stdout.getvalue(), stderr.getvalue(), out)
    return runs


def test_a_slave_failure_is_the_same_one_line_in_one_and_two_processes(aborted_runs):
    lines = {}
    for processes, (code, _, err, out) in aborted_runs.items():
        assert code == 1
        errors = [line for line in err.splitlines() if line.startswith("teleop sim: error:")]
        assert len(errors) == 1 and "Traceback" not in err, err
        m = ONE_LINE.match(errors[0])
        assert m, errors[0]
        assert m.group(3) == str(out) and float(m.group(2)) > 0.75  # past the limit and its tolerance
        lines[processes] = errors[0].replace(str(out), "OUT")
    assert lines[1] == lines[2]


def test_a_faulted_run_keeps_its_recording_report_and_plots(aborted_runs):
    for processes, (_, stdout, _, out) in aborted_runs.items():
        report = json.loads(stdout)  # still exactly one JSON object on stdout
        assert report == json.loads((out / "report.json").read_text())
        assert "failed" not in report  # no abort: the slave held its safe state to the end
        (fault,) = report["faults"]
        assert fault["side"] == "slave" and 0.0 < fault["t_s"] < 1.0
        assert fault["message"].startswith("q of joint shoulder_2 = ")
        assert report["sim_time_s"] == pytest.approx(1.0)  # the whole run
        summary = read_summary(out / "recording.mcap")
        assert summary.n_cycles == 1000 and not summary.missing
        for plot in ("position_tracking.png", "force_tracking.png", "torque_tracking.png"):
            assert (out / plot).stat().st_size > 10_000
        assert report["processes"] == processes
    reports = [json.loads(stdout) for _, stdout, _, _ in aborted_runs.values()]
    assert reports[0]["link_lost"] == reports[1]["link_lost"] > 0  # both sides' losses
    assert reports[0]["faults"] == reports[1]["faults"]


def test_a_master_side_failure_in_two_processes_stops_the_slave_and_keeps_the_cycles_before():
    """A TeleopError out of a side's half (its simulated hardware: a plant that became non-finite) ends the run."""
    simulation = LockstepSimulation(MASTER, load_slave_config(SHIPPED_SLAVE), SIM, free_space())
    healthy = simulation.master_half

    def failing(k, rec=None, row=0):
        if k == 120:
            raise SimulationError("joint reference[3] = nan is not finite")
        return healthy(k, rec, row)

    simulation.master_half = failing
    with pytest.raises(RunAborted) as info:
        run_parallel(simulation, 400)
    exc = info.value
    assert (exc.side, exc.cycle, exc.t_s) == ("master", 120, pytest.approx(0.12))
    assert str(exc) == "master stopped at cycle 120 (t = 0.120 s): joint reference[3] = nan is not finite"
    assert exc.record.n_cycles == 120 and exc.record.t_s[-1] == pytest.approx(0.119)
    # (the leak guard checks that the slave process is gone)


def test_a_slave_failure_in_one_process_keeps_the_cycles_before():
    simulation = LockstepSimulation(MASTER, load_slave_config(SHIPPED_SLAVE), SIM, free_space())
    healthy = simulation.slave_half

    def failing(k, rec=None, row=0):
        if k == 50:
            raise SimulationError("dq[1] = inf is not finite")
        return healthy(k, rec, row)

    simulation.slave_half = failing
    with pytest.raises(RunAborted, match=r"^slave stopped at cycle 50 \(t = 0\.050 s\): dq\[1\] = inf") as info:
        simulation.run(200)
    assert info.value.record.n_cycles == 50


# --- reach -------------------------------------------------------------------------------------------------


def test_a_scenario_out_of_the_arms_reach_is_refused_before_the_run_saying_by_how_much(tmp_path, capsys):
    slave = weak_shoulder_config(tmp_path)  # shoulder_2 cannot pass 0.7 rad: the forward reach is cut
    out = tmp_path / "never"
    code = cli.main(["sim", "free-space", "--slave", str(slave), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    m = re.search(r"scenario 'free-space' does not fit the arm at this home pose: its target at t = ([0-9.]+) s "
                  r"\(tool offset \[[^\]]+\] m, rotation \[[^\]]+\] rad\) is out of reach by ([0-9.]+) mm and "
                  r"([0-9.]+) deg; at their limits: shoulder_2", err)
    assert m, err
    assert float(m.group(2)) > 1.0 and not out.exists()  # refused before anything ran or was written


def test_the_reach_check_judges_only_the_part_that_runs(tmp_path, capsys):
    slave = weak_shoulder_config(tmp_path)
    args = ["sim", "free-space", "--slave", str(slave), "--no-recording", "--processes", "1", "--json"]
    # the first miss is after 1 s: a 0.1 s run is not refused (it is the sagging shoulder that stops it)
    assert cli.main([*args, "--duration", "0.1", "--out", str(tmp_path / "a")]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("config", [SHIPPED_SLAVE, MODELS / "srs_gripper7.toml"])
@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_the_papers_scenarios_fit_the_shipped_arm_and_the_new_users_arm(config, name):
    from teleop.controllers.models import slave_model
    from teleop.controllers.slave_pipeline import SlavePipeline

    cfg = load_slave_config(config)
    pipe = SlavePipeline(cfg, slave_model(cfg))
    assert first_unreachable(pipe.configuration_control, pipe.home_q(), SCENARIOS[name],
                             tuple(j.name for j in cfg.robot.joints)) is None


def test_a_target_beyond_the_arms_length_misses_by_the_excess():
    """Straight out 2 m from a 0.86 m arm: the miss is the distance left over, within the stretched pose's slack."""
    from teleop.controllers.models import slave_model
    from teleop.controllers.slave_pipeline import SlavePipeline

    cfg = load_slave_config(SHIPPED_SLAVE)
    pipe = SlavePipeline(cfg, slave_model(cfg))
    far = Scenario("far", "out of reach", 2.0, (), (Waypoint(0.0, (0.0, 0.0, 0.0)), Waypoint(2.0, (2.0, 0.0, 0.0))))
    miss = first_unreachable(pipe.configuration_control, pipe.home_q(), far, tuple(j.name for j in cfg.robot.joints))
    assert miss is not None and miss.t_s < 2.0
    assert 1.0 < miss.worst_position_miss_m < 2.0 and miss.worst_t_s == 2.0


def test_the_reach_check_leaves_the_run_unchanged_bit_for_bit():
    """It solves the IK on the pipeline's own kinematics before the run: the record is the one without it."""
    slave = load_slave_config(SHIPPED_SLAVE)
    checked = LockstepSimulation(MASTER, slave, SIM, free_space())
    names = tuple(j.name for j in slave.robot.joints)
    assert first_unreachable(checked.slave.configuration_control, checked.slave.home_q(), free_space(), names) is None
    fresh = LockstepSimulation(MASTER, slave, SIM, free_space())
    a, b = checked.run(300), fresh.run(300)
    assert a.equal(b), a.first_difference(b)
