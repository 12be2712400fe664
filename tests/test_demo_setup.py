"""The files of a real-time demo run: the shipped demo configs with free ports and the run's folder."""

from __future__ import annotations

import tomllib

import pytest

from teleop.rt.config import SHIPPED_CONFIG_DIR
from teleop.errors import ConfigError
from teleop.rt.demo_setup import DEMO_CONFIG_DIR, RUN_MARKER, free_udp_ports, prepare, toml_text
from teleop.rt.node_config import load_node_setup


@pytest.mark.parametrize("path", sorted(SHIPPED_CONFIG_DIR.rglob("*.toml")),
                         ids=lambda p: str(p.relative_to(SHIPPED_CONFIG_DIR)))
def test_toml_text_round_trips_every_shipped_config_file(path):
    """Node, link, side and hardware files alike: tables, arrays of tables, inline tables, arrays."""
    doc = tomllib.loads(path.read_text())
    assert tomllib.loads(toml_text(doc)) == doc


def test_free_udp_ports_are_distinct():
    ports = free_udp_ports(6)
    assert len(set(ports)) == 6 and all(1024 <= p <= 65535 for p in ports)


def test_a_runs_node_files_load_with_its_ports_and_folder(tmp_path):
    files = prepare(tmp_path / "run")
    ports = [*files.board_port.values(), *files.link_port.values()]
    assert len(set(ports)) == 4
    for side, peer in (("master", "slave"), ("slave", "master")):
        setup = load_node_setup(files.node_config[side])
        assert setup.node.side == side
        assert setup.hardware.io_board.port == files.board_port[side]
        assert setup.link.bind == ("127.0.0.1", files.link_port[side])
        assert setup.link.peer == ("127.0.0.1", files.link_port[peer])
        assert setup.recording_path == files.recording[side] == (tmp_path / "run" / f"{side}.mcap").resolve()
        assert setup.duration_s is None  # the demo stops the nodes itself
        assert files.hardware_config[side].is_file()


def _demo_source(tmp_path, name: str, **named_cpus) -> "Path":
    """A copy of the demo's config folder whose node files name the given CPUs (side=[cpus])."""
    source = tmp_path / name
    source.mkdir()
    for f in DEMO_CONFIG_DIR.iterdir():
        if f.is_file():
            (source / f.name).write_text(f.read_text())
    (source / "hardware").symlink_to((DEMO_CONFIG_DIR / "hardware").resolve())
    for side, cpus in named_cpus.items():
        path = source / f"node_{side}.toml"
        path.write_text(path.read_text().replace("[node.realtime]\n", f"[node.realtime]\ncpus = {cpus}\n", 1))
    return source


def test_each_node_of_a_run_goes_on_its_own_cpu_unless_its_file_names_cpus(tmp_path, monkeypatch):
    import os

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2})
    files = prepare(tmp_path / "run")
    assert files.cpus == {"master": (0,), "slave": (2,)}
    assert files.node_priority == {"master": 80, "slave": 80}
    for side, cpu in (("master", 0), ("slave", 2)):
        assert load_node_setup(files.node_config[side]).realtime.cpus == (cpu,)
    named = prepare(tmp_path / "named", source=_demo_source(tmp_path, "s1", slave=[1]))
    assert named.cpus == {"master": (0,), "slave": (1,)}
    assert load_node_setup(named.node_config["slave"]).realtime.cpus == (1,)


def test_a_cpu_one_node_names_is_not_given_to_the_other(tmp_path, monkeypatch):
    import os

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    files = prepare(tmp_path / "m1", source=_demo_source(tmp_path, "s1", master=[1]))
    assert files.cpus == {"master": (1,), "slave": (0,)}
    files = prepare(tmp_path / "m01", source=_demo_source(tmp_path, "s01", master=[0, 1]))
    assert files.cpus is None  # none left for the slave: the scheduler places it, the master keeps its own
    assert load_node_setup(files.node_config["master"]).realtime.cpus == (0, 1)
    assert load_node_setup(files.node_config["slave"]).realtime.cpus == ()


def test_a_cpu_the_machine_does_not_offer_is_refused_naming_the_file(tmp_path, monkeypatch):
    import os

    from teleop.errors import ConfigError

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    source = _demo_source(tmp_path, "s7", slave=[7])
    with pytest.raises(ConfigError, match=r"node_slave.toml: node.realtime.cpus = \[7\]: CPU 7 is not one .* "
                                          r"allowed: \[0, 1\]"):
        prepare(tmp_path / "run", source=source)


def test_on_one_cpu_everything_shares_it_and_the_simulators_run_above_the_nodes(tmp_path, monkeypatch):
    import os

    from teleop.rt.placement import simulator_priority

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {3})
    single = prepare(tmp_path / "single")
    assert single.cpus is None and load_node_setup(single.node_config["master"]).realtime.cpus == ()
    assert simulator_priority(80, paired=False) == 85 and simulator_priority(80, paired=True) == 79


def test_a_run_into_a_used_folder_drops_the_earlier_runs_files_and_nothing_else(tmp_path):
    """A run ended early writes only part of its files, and its report must never read the last run's recordings
    as its own; the earlier run's black boxes would read as this run's faults."""
    run = tmp_path / "run"
    prepare(run)  # the earlier run's folder
    (run / "logs").mkdir(exist_ok=True)
    stale = [run / "slave.blackbox-440.mcap", run / "master.blackbox-17.mcap", run / "master.mcap",
             run / "slave.mcap.part", run / "truth_slave.npz", run / "report.json", run / "force_tracking.png",
             run / "logs" / "master.log", run / "logs" / "slave.json"]
    kept = [run / "notes.txt", run / "other.blackbox-3.mcap", run / "slave.blackbox-440.mcap.bak", run / "mine.png",
            run / "logs" / "notes.log"]
    for path in (*stale, *kept):
        path.write_bytes(b"x")
    prepare(run)
    assert not any(path.exists() for path in stale)
    assert all(path.exists() for path in kept)


def test_a_folder_no_run_wrote_is_refused_when_a_run_would_overwrite_its_files(tmp_path):
    """`--out .` in a project's root: its config/link.toml and config/node_master.toml are the project's own and a
    report.json may be anything; the run is refused naming them, and nothing is touched."""
    project = tmp_path / "project"
    (project / "config").mkdir(parents=True)
    own = {project / "config" / "link.toml": b"[master]\n", project / "config" / "node_master.toml": b"[node]\n",
           project / "report.json": b"{}", project / "README.md": b"mine"}
    for path, data in own.items():
        path.write_bytes(data)
    with pytest.raises(ConfigError) as err:
        prepare(project)
    text = str(err.value)
    assert "--out" in text and "config/link.toml" in text and "report.json" in text and RUN_MARKER in text
    assert all(path.read_bytes() == data for path, data in own.items())
    assert not (project / RUN_MARKER).exists() and sorted(project.rglob("*")) == sorted([*own, project / "config"])


def test_a_new_folder_and_a_folder_of_other_files_are_taken_and_marked(tmp_path):
    prepare(tmp_path / "new" / "run")
    assert (tmp_path / "new" / "run" / RUN_MARKER).is_file()
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    prepare(other)
    assert (other / "notes.txt").read_text() == "mine" and (other / RUN_MARKER).is_file()


def test_a_run_folder_from_before_the_marker_is_known_by_its_node_file_and_recording(tmp_path):
    run = tmp_path / "run"
    prepare(run)
    (run / RUN_MARKER).unlink()
    (run / "report.json").write_text("{}")
    (run / "slave.mcap").write_bytes(b"x")
    prepare(run)  # config/node_master.toml's first line is a run's, and a run's recording is beside it
    assert not (run / "report.json").exists() and (run / RUN_MARKER).is_file()


def test_a_node_file_copied_from_a_run_does_not_make_a_project_a_run_folder(tmp_path):
    run = tmp_path / "run"
    prepare(run)
    project = tmp_path / "project"
    (project / "config").mkdir(parents=True)
    (project / "config" / "node_master.toml").write_text((run / "config" / "node_master.toml").read_text())
    (project / "config" / "link.toml").write_text("[master]\n")
    with pytest.raises(ConfigError):
        prepare(project)
    assert (project / "config" / "link.toml").read_text() == "[master]\n"


@pytest.mark.parametrize("sub", ["config", "logs"])
def test_a_run_folder_whose_config_or_logs_is_a_link_elsewhere_is_refused(tmp_path, sub):
    run = tmp_path / "run"
    prepare(run)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "master.log").write_text("mine")
    (elsewhere / "link.toml").write_text("mine")
    target = run / sub
    if target.exists():
        for f in target.iterdir():
            f.unlink()
        target.rmdir()
    target.symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(ConfigError, match="symbolic link"):
        prepare(run)
    assert (elsewhere / "master.log").read_text() == "mine" and (elsewhere / "link.toml").read_text() == "mine"


@pytest.mark.parametrize("sub", ["config", "logs"])
def test_a_run_folder_whose_config_or_logs_is_a_file_is_refused_before_anything_is_touched(tmp_path, sub):
    """A run writes into config/ and logs/: a file of that name is refused (exit 2) at set-up, not found by the
    run once its processes start; the folder is left as it was."""
    run = tmp_path / "o2"
    run.mkdir()
    (run / RUN_MARKER).write_text("")
    (run / sub).write_text("x\n")
    (run / "report.json").write_text("{}")  # an earlier run's, which a run taking the folder would remove
    with pytest.raises(ConfigError, match=rf"--out {run}: {sub} is a file, not a folder"):
        prepare(run)
    assert (run / sub).read_text() == "x\n" and (run / "report.json").exists()
    assert sorted(p.name for p in run.iterdir()) == sorted([RUN_MARKER, sub, "report.json"])
