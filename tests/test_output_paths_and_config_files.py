"""Paths a user gives: a config file that cannot be read and an --out that cannot be written are each one clear
error naming the option or file (exit 2), before any work starts, never a traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from teleop.errors import ConfigError
from teleop.rt.output_paths import output_file, output_folder
from teleop.toml_file import read_toml_file

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def a_file(tmp_path):
    path = tmp_path / "a_file"
    path.write_text("x")
    return path


def test_an_output_folder_is_created_with_its_parents(tmp_path):
    assert output_folder(tmp_path / "a" / "b").is_dir()
    assert output_folder(tmp_path / "a" / "b").is_dir()  # and may exist already


def test_an_output_folder_that_is_a_file_or_cannot_be_made_is_refused_naming_it(tmp_path, a_file):
    with pytest.raises(ConfigError, match=r"--out .*a_file: is a file, not a folder"):
        output_folder(a_file)
    with pytest.raises(ConfigError, match=r"--run .*a_file/sub: cannot be created \(Not a directory\)"):
        output_folder(a_file / "sub", "--run")


def test_an_output_file_gets_its_folder_and_a_folder_is_not_a_file(tmp_path, a_file):
    assert output_file(tmp_path / "plots" / "x.png").parent.is_dir()
    with pytest.raises(ConfigError, match="is a folder; give the path of the file"):
        output_file(tmp_path)
    with pytest.raises(ConfigError, match=r"x.png: its folder .*a_file is a file, not a folder"):
        output_file(a_file / "x.png")


@pytest.mark.parametrize("content, message", [
    (None, "is a folder; give the path of a .toml config file"),
    (b"\x00\xff\xfe", "not a text file"),
    (b"a = = 1", "not valid TOML"),
])
def test_a_config_that_is_a_folder_binary_or_not_toml_is_a_config_error(tmp_path, content, message):
    path = tmp_path / "cfg"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    with pytest.raises(ConfigError, match=message):
        read_toml_file(path)
    with pytest.raises(ConfigError, match="no such config file"):
        read_toml_file(tmp_path / "missing.toml")


@pytest.mark.parametrize("argv", [
    ["master", "--config", "{dir}"],
    ["diag", "busload", "--config", "{dir}"],
    ["sim", "free-space", "--duration", "0.1", "--out", "{file}"],
    ["demo", "--duration", "1", "--out", "{file}"],
    ["analyze", "--no-simulation", "--out", "{file}/plot.png"],
    ["stability-map", "--out", "{dir}"],
])
def test_the_commands_say_the_bad_path_and_exit_2(tmp_path, a_file, argv):
    args = [a.format(dir=tmp_path, file=a_file) for a in argv]
    done = subprocess.run([sys.executable, "-m", "teleop.rt.cli", *args], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert str(tmp_path) in done.stderr and "error:" in done.stderr


def test_a_plot_path_must_name_a_figure_format(tmp_path):
    from teleop.rt.output_paths import output_figure

    assert output_figure(tmp_path / "a.png").name == "a.png" and output_figure(tmp_path / "b.PDF")
    with pytest.raises(ConfigError, match=r"\.txt is not a figure format; allowed .*\.png"):
        output_figure(tmp_path / "plot.txt")
    with pytest.raises(ConfigError, match="no suffix is not a figure format"):
        output_figure(tmp_path / "plot")


LONG_NAME = "a" * 300  # longer than any file system's 255-byte name


def test_a_path_the_system_refuses_is_one_short_line_with_its_reason_not_a_traceback(tmp_path):
    """Every OSError of looking the path up or creating it (here ENAMETOOLONG) is a ConfigError naming the option,
    the path shortened to a readable line, and the system's reason."""
    for check, path in ((output_file, tmp_path / f"{LONG_NAME}.mcap"), (output_folder, tmp_path / LONG_NAME),
                        (output_file, tmp_path / LONG_NAME / "x.mcap")):
        with pytest.raises(ConfigError) as err:
            check(path, "--record")
        text = str(err.value)
        assert text.startswith(f"--record {tmp_path}") and "(File name too long)" in text
        assert len(text) < 300 and f"({len(str(path))} characters)" in text and "\n" not in text


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc")
def test_a_file_that_cannot_be_created_is_refused_even_where_access_allows_it():
    """root passes access() on /proc, where no file can be made: the check creates the file to know."""
    with pytest.raises(ConfigError, match=r"^--record /proc/x\.mcap: cannot be created \("):
        output_file("/proc/x.mcap", "--record")


def test_checking_an_output_file_leaves_nothing_behind_and_an_existing_one_as_it_was(tmp_path):
    new = tmp_path / "new.mcap"
    assert output_file(new) == new and not new.exists()
    old = tmp_path / "old.mcap"
    old.write_bytes(b"recorded")
    assert output_file(old) == old and old.read_bytes() == b"recorded"


def test_an_output_that_is_one_of_the_inputs_is_refused_naming_both(tmp_path, a_file):
    from teleop.rt.output_paths import not_an_input

    not_an_input(tmp_path / "other.npz", "--truth", {"--config": a_file, "--sim": None})
    (tmp_path / "sub").mkdir()
    another_spelling = tmp_path / "sub" / ".." / "a_file"
    with pytest.raises(ConfigError, match=r"--truth .*/sub/\.\./a_file: is --config \(.*a_file\), which this run"):
        not_an_input(another_spelling, "--truth", {"--sim": tmp_path / "sim.toml", "--config": a_file})


@pytest.mark.parametrize("argv, option", [
    (["master", "--config", "{root}/config/demo/node_master.toml", "--duration", "1", "--record",
      "{tmp}/" + LONG_NAME + ".mcap"], "--record"),
    (["demo", "--duration", "1", "--out", "{tmp}/" + LONG_NAME], "--out"),
    (["bench", "soak", "--minutes", "0.1", "--out", "{tmp}/" + LONG_NAME], "--out"),
    (["log", "plot", "{tmp}/rec.mcap", "--out", "{tmp}/" + LONG_NAME + ".png"], "--out"),
    (["sim-hw", "master", "--config", "{root}/config/demo/hardware/master_io_board.toml", "--scenario", "free-space",
      "--duration", "1", "--truth", "{tmp}/" + LONG_NAME + ".npz"], "--truth"),
])
def test_the_commands_say_a_name_too_long_and_exit_2(tmp_path, argv, option):
    from log_files import write_cycles

    write_cycles(tmp_path / "rec.mcap", 20)
    args = [a.format(root=ROOT, tmp=tmp_path) for a in argv]
    done = subprocess.run([sys.executable, "-m", "teleop.rt.cli", *args], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert f"error: {option} {tmp_path}/" in line and "(File name too long)" in line and len(line) < 400
