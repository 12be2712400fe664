"""The option blocks several commands share (teleop/rt/commands/options.py): the same flags, defaults and help
wherever they appear."""

import argparse
from pathlib import Path

import pytest

from teleop.rt.commands.options import add_can_bus_options, add_config_file_options
from teleop.rt.config import DEFAULT_MASTER_CONFIG, DEFAULT_SIM_CONFIG, DEFAULT_SLAVE_CONFIG


def _parser(add):
    p = argparse.ArgumentParser(prog="t")
    add(p)
    return p


def test_config_files_default_to_the_shipped_ones_and_say_so():
    p = _parser(add_config_file_options)
    args = p.parse_args([])
    assert (args.master, args.slave, args.sim) == (DEFAULT_MASTER_CONFIG, DEFAULT_SLAVE_CONFIG, DEFAULT_SIM_CONFIG)
    helps = {a.dest: a.help for a in p._actions}
    for dest, default in (("master", DEFAULT_MASTER_CONFIG), ("slave", DEFAULT_SLAVE_CONFIG),
                          ("sim", DEFAULT_SIM_CONFIG)):
        assert helps[dest].endswith(f"(default: {default})")


def test_config_files_given_are_paths_and_sim_can_be_left_out():
    p = _parser(lambda q: add_config_file_options(q, sim=None))
    args = p.parse_args(["--master", "m.toml", "--slave", "s.toml"])
    assert (args.master, args.slave) == (Path("m.toml"), Path("s.toml")) and not hasattr(args, "sim")
    with pytest.raises(SystemExit) as info:
        p.parse_args(["--sim", "x.toml"])
    assert info.value.code == 2


def test_can_bus_options_default_to_the_files_buses():
    p = _parser(lambda q: add_can_bus_options(q, "why (default: the file's)"))
    assert vars(p.parse_args([])) == {"can_interface": None, "can_channel_prefix": ""}
    args = p.parse_args(["--can-interface", "teleop_ipc", "--can-channel-prefix", "hil-"])
    assert (args.can_interface, args.can_channel_prefix) == ("teleop_ipc", "hil-")
    assert {a.dest: a.help for a in p._actions}["can_interface"] == "why (default: the file's)"


@pytest.mark.parametrize("text, words", [("0", "allowed > 0 [ms], whole periods"),
                                         ("inf", "allowed > 0 [ms], whole periods"),
                                         ("x", "expected a number, allowed > 0 [ms], whole periods")])
def test_a_number_option_names_the_option_the_value_and_what_is_allowed_with_why(text, words):
    from teleop.rt.commands.options import number_option

    parse = number_option("--delay-ms", 0.0, low_open=True, why=" [ms], whole periods")
    with pytest.raises(argparse.ArgumentTypeError) as info:
        parse(text)
    assert str(info.value) == f"--delay-ms = {text!r}: {words}"
    assert parse("2") == 2.0


def test_ctrl_c_in_any_command_is_one_line_and_exit_130(monkeypatch, capsys):
    """KeyboardInterrupt (Ctrl-C) after the command's own clean-up ran: no traceback, the shell's 128 + SIGINT."""
    from teleop.rt import cli
    from teleop.rt.commands import bench

    def interrupted(_args):
        raise KeyboardInterrupt

    monkeypatch.setattr(bench, "run_sim", interrupted)
    assert cli.main(["bench", "sim"]) == 130
    assert capsys.readouterr().err.strip() == "teleop bench: interrupted (Ctrl-C)"
