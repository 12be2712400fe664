"""`teleop sim workspace-edge`: the operator pushes the master into each wall in turn; and how a fault ends a run."""

import json
from pathlib import Path

import numpy as np
import pytest

from teleop.controllers.master_pipeline import MasterPipeline
from teleop.controllers.node_state import NodeState
from teleop.controllers.slave_pipeline import SlavePipeline
from teleop.errors import RunAborted, UnsafeCommand
from teleop.rt import cli
from teleop.rt.config import load_master_config, load_slave_config, read_toml
from teleop.schema import build
from teleop.rt.lockstep import LockstepSimulation, cycles_for
from teleop.rt.lockstep_parallel import run_parallel
from teleop.sim_hw.scenarios import WALL_TARGETS_M, exploration, workspace_edge
from teleop.sim_hw.sim_config import SimConfig
from teleop.sim_hw.wall_metrics import summarize_walls

ROOT = Path(__file__).resolve().parents[1]
MASTER = load_master_config(ROOT / "config/master.toml")
SLAVE = load_slave_config(ROOT / "config/slave.toml")
SIM = build(SimConfig, read_toml(ROOT / "config/sim.toml"), "config/sim.toml")


def test_every_wall_holds_a_10_n_push_without_a_fault():
    """The scenario as shipped (tests/test_master_wall.py pushes each wall with the lightest arm as well)."""
    scenario = workspace_edge()
    simulation = LockstepSimulation(MASTER, SLAVE, SIM, scenario)
    rec = simulation.run(cycles_for(scenario.duration_s, simulation.period_s))
    r = summarize_walls(rec, simulation.master.lo, simulation.master.hi, simulation.period_s)
    assert len(rec) == cycles_for(scenario.duration_s, simulation.period_s)  # no fault ended it
    assert r["wall_penetration_max_mm"] <= 3.0
    assert r["handle_tracking_max_mm"] <= 3.0
    # each wall was met once, in the script's order, and held the hand's push (the hand feels it)
    assert [w["wall"] for w in r["walls"]] == list(WALL_TARGETS_M)
    for w in r["walls"]:
        assert w["duration_s"] >= 0.3 and w["push_mean_n"] >= 9.0, w
    # and before each push (and at the end) the handle was back near the centre: nothing sticks to a wall (the
    # hand on the handle is a lightly damped spring, so it still swings by a few cm about its intent there)
    starts = [int(round((0.5 + 3.2 * i) / simulation.period_s)) for i in range(6)] + [len(rec) - 1]
    for k in starts:
        assert np.linalg.norm(rec.master_p_handle_m[k] - rec.master_p_handle_m[0]) < 0.05, k


def test_the_wall_figures_are_what_the_record_shows():
    """summarize_walls on a hand-made record: one excursion beyond +y."""
    scenario = workspace_edge(walls=("+y",))
    simulation = LockstepSimulation(MASTER, SLAVE, SIM, scenario)
    rec = simulation.new_record(5)
    lo, hi = simulation.master.lo, simulation.master.hi
    inside = 0.5 * (lo + hi)
    inside[1] = hi[1] - 0.001  # 1 mm before the +y wall
    rec.master_p_handle_m[:] = inside
    rec.master_p_ref_m[:] = inside
    rec.master_wrench_operator[:] = 0.0
    rec.master_p_ref_m[2:4, 1] = hi[1] + 0.001
    rec.master_p_handle_m[3, 1] = hi[1] + 0.002
    rec.master_wrench_operator[2:4, 1] = (8.0, 10.0)
    r = summarize_walls(rec, lo, hi, 1e-3)
    assert r["wall_penetration_max_mm"] == pytest.approx(2.0)
    # the handle of cycle k + 1 against the reference of cycle k: 1 mm (cycle 3 against 2), 2 mm (4 against 3)
    assert r["handle_tracking_max_mm"] == pytest.approx(2.0)
    assert r["walls"] == [{"wall": "+y", "t_start_s": 0.002, "duration_s": 0.002, "penetration_max_mm": 2.0,
                           "push_max_n": 10.0, "push_mean_n": 9.0}]


def test_an_unknown_wall_is_refused_naming_the_allowed_ones():
    with pytest.raises(ValueError, match=r"walls = \('\+w',\): allowed one or more of \+x, -x, \+y, -y, \+z, -z"):
        workspace_edge(walls=("+w",))


def test_cli_json_has_the_wall_keys_and_no_faults(tmp_path, capsys):
    code = cli.main(["sim", "workspace-edge", "--duration", "2.5", "--json", "--no-recording",
                     "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0 and out.count("\n") == 1
    report = json.loads(out)
    assert report["faults"] == []
    assert 0.0 < report["wall_penetration_max_mm"] <= 3.0 and report["handle_tracking_max_mm"] <= 3.0
    assert report["walls"][0]["wall"] == "+x"
    assert json.loads((tmp_path / "report.json").read_text())["faults"] == []


def refusing(method, cycle):
    """A pipeline step that refuses its input in the given cycle (counted per call), as a limit check would."""
    calls = []

    def step(self, *args, **kwargs):
        calls.append(None)
        if len(calls) == cycle + 1:
            raise UnsafeCommand("q of joint q4 = -0.1 outside [-6.1, -0.2] (tolerance 0.05)")
        return method(self, *args, **kwargs)

    return step


@pytest.mark.parametrize("processes", [1, 2])
@pytest.mark.parametrize("side, pipeline", [("master", MasterPipeline), ("slave", SlavePipeline)])
def test_a_fault_moves_the_side_to_its_safe_state_in_its_cycle_and_the_run_goes_on(monkeypatch, processes, side,
                                                                                   pipeline):
    monkeypatch.setattr(pipeline, "step", refusing(pipeline.step, 150))
    simulation = LockstepSimulation(MASTER, SLAVE, SIM, exploration(presses=1))
    rec = simulation.run(400) if processes == 1 else run_parallel(simulation, 400)
    assert len(rec) == 400
    reason = "q of joint q4 = -0.1 outside [-6.1, -0.2] (tolerance 0.05)"
    assert simulation.faults() == [{"side": side, "t_s": 0.15, "message": reason}]
    assert (150, side, f"{side}: ENGAGED -> FAULT: {reason}") in simulation.events
    state = getattr(rec, f"{side}_state")
    assert np.all(state[:150] != NodeState.FAULT) and np.all(state[150:] == NodeState.FAULT)
    # the other side lets go: the slave's clutch opens when the master's engage goes off; the master displays
    # nothing of a faulted slave
    other = rec.slave_state if side == "master" else rec.master_state
    assert np.all(other != NodeState.FAULT)
    if side == "master":
        assert np.all(rec.slave_state[160:] == NodeState.READY)
    else:
        assert not rec.master_wrench_displayed[160:].any()
    assert np.all(np.isfinite(rec.master_p_ref_m)) and np.all(np.isfinite(rec.slave_p_tool_m))


def test_cli_exits_1_on_a_fault_and_lists_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(MasterPipeline, "step", refusing(MasterPipeline.step, 300))
    code = cli.main(["sim", "workspace-edge", "--duration", "1", "--json", "--no-recording", "--processes", "1",
                     "--out", str(tmp_path)])
    report = json.loads(capsys.readouterr().out)
    assert code == 1
    assert [(f["side"], f["t_s"]) for f in report["faults"]] == [("master", 0.3)]
    assert report["faults"][0]["message"].startswith("q of joint q4 = -0.1 outside")
    assert report["sim_time_s"] == 1.0  # the run went on, the master in its safe state
