"""Paths a user gives: a config file that cannot be read and an --out that cannot be written are each one clear
error naming the option or file (exit 2), before any work starts, never a traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from teleop.errors import ConfigError
from teleop.rt.output_paths import output_file, output_folder
from teleop.toml_file import read_toml_file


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
