"""The command line a new user meets first: `config describe|check|frames`, the help of every option, the
version, and the shipped defaults found from any working directory."""

import argparse
import json
import re
from pathlib import Path

import numpy as np
import pytest

from teleop.rt import cli
from teleop.rt.config import DEFAULT_MASTER_CONFIG, DEFAULT_SIM_CONFIG, DEFAULT_SLAVE_CONFIG

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "tests" / "models"
NEW_ARM_URDF = MODELS / "srs_gripper7.urdf"
LOCK_FINGERS = ["--lock", "gripper_finger_left_joint=0.02", "--lock", "gripper_finger_right_joint=0.02"]


def run_cli(args, capsys):
    code = cli.main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


# --- describe ----------------------------------------------------------------------------------------------


def describe_rows(side, capsys) -> dict[str, dict]:
    code, out, _ = run_cli(["config", "describe", side, "--json"], capsys)
    assert code == 0
    return {row["key"]: row for row in json.loads(out)["keys"]}


def test_describe_shows_the_keys_inside_the_joint_tables_with_type_range_and_default(capsys):
    rows = describe_rows("slave", capsys)
    assert rows["robot.joints"]["type"] == "7 x JointSpec table"
    assert rows["robot.joints[].efficiency"]["type"] == "float > 0 and <= 1"
    assert rows["robot.joints[].efficiency"]["text"].startswith("default: 0.85")
    assert rows["robot.joints[].encoder_counts_per_motor_rev"]["type"] == "int > 0"
    assert rows["robot.joints[].gear_ratio"]["text"].startswith("required")
    assert rows["robot.locked_joints[].position_rad"]["type"] == "float"
    assert rows["robot.tool_offset.xyz_m"]["type"] == "3 x float"
    assert rows["impedance.mass_kg"]["type"] == "3 x float > 0"
    assert rows["impedance.mass_kg"]["text"] == "default: [2, 2, 2]"
    assert rows["robot.home_q_rad"]["type"] == "7 x float, optional"


@pytest.mark.parametrize("side", ["master", "slave", "sim"])
def test_every_key_a_shipped_config_sets_is_described(side, capsys):
    """Each key of the shipped TOML (nested tables and arrays of tables included) has its row."""
    import tomllib

    rows = describe_rows(side, capsys)

    def keys(table, prefix=""):
        for k, v in table.items():
            key = f"{prefix}{k}"
            if isinstance(v, dict):
                yield from keys(v, key + ".")
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                yield key
                for item in v:
                    yield from keys(item, key + "[].")
            else:
                yield key

    shipped = tomllib.loads((ROOT / "config" / f"{side}.toml").read_text())
    missing = sorted(set(keys(shipped)) - set(rows))
    assert missing == []
    code, out, _ = run_cli(["config", "describe", side], capsys)
    assert code == 0 and " tuple " not in out  # no bare tuple left in the human form


def test_the_command_each_shipped_config_comment_names_runs(capsys):
    for path in sorted((ROOT / "config").glob("*.toml")):
        commands = re.findall(r"`(teleop [^`]+)`", path.read_text().split("\n\n")[0])
        assert commands, f"{path.name} names no command"
        for command in commands:
            code, _, err = run_cli(command.split()[1:], capsys)
            assert code == 0, f"{path.name}: {command}: {err}"


# --- check -------------------------------------------------------------------------------------------------


def test_check_prints_the_warnings_and_strict_makes_them_fail(capsys):
    iiwa = str(MODELS / "iiwa_like7.toml")  # a3-a5 drives give twice their torque limits; no rotor inertia
    code, out, _ = run_cli(["config", "check", "slave", iiwa, "--json"], capsys)
    summary = json.loads(out)
    assert code == 0 and summary["valid"] is True
    assert [w.split(":")[0] for w in summary["warnings"][:3]] == ["joint a3", "joint a4", "joint a5"]
    assert summary["warnings"][3].startswith("stiffness_control.damping gives D T / M = 4.65")
    assert run_cli(["config", "check", "slave", iiwa, "--strict"], capsys)[0] == 1
    assert run_cli(["config", "check", "slave", str(DEFAULT_SLAVE_CONFIG), "--strict"], capsys)[0] == 0


# --- frames ------------------------------------------------------------------------------------------------


def frames_json(args, capsys) -> dict:
    code, out, err = run_cli(["config", "frames", "slave", *args, "--json"], capsys)
    assert code == 0, err
    return json.loads(out)


def test_frames_finds_the_new_arms_shoulder_elbow_wrist_as_its_config_names_them(capsys):
    import tomllib

    found = frames_json([str(NEW_ARM_URDF), *LOCK_FINGERS], capsys)
    config = tomllib.loads((MODELS / "srs_gripper7.toml").read_text())["robot"]
    for key in ("shoulder_frame", "elbow_frame", "wrist_frame"):
        assert found["suggested"][key] == config[key]
    # the tool and sensor offsets hang on the frames suggested for them
    assert found["suggested"]["sensor_frame"] == config["sensor_offset"]["parent_frame"]
    assert found["suggested"]["tool_frame"] == config["tool_offset"]["parent_frame"]
    assert all("finger" not in name for name in found["candidates"]["flange"])


@pytest.mark.parametrize("urdf, home", [
    (NEW_ARM_URDF, "0.3,0.5,-0.2,1.3,0.4,1.2,0.1"),
    (MODELS / "iiwa_like7.urdf", None),
    (ROOT / "teleop" / "models" / "slave_srs7.urdf", "0,0.6,0,1.4,0,1.14,0"),
])
def test_the_shoulder_and_wrist_candidates_lie_on_their_three_axes_at_any_pose(urdf, home, capsys):
    """The candidates sit at the axes' intersection point, which the finder computes independently."""
    args = [str(urdf)] + (LOCK_FINGERS if urdf == NEW_ARM_URDF else []) + (["--home-q-rad", home] if home else [])
    found = frames_json(args, capsys)
    positions = {f["name"]: np.array(f["position_m"]) for f in found["frames"]}
    for role in ("shoulder", "wrist"):
        x = found["intersections"][role]
        assert x["meet"] is True and found["candidates"][role]
        for name in found["candidates"][role]:
            np.testing.assert_allclose(positions[name], x["point_m"], atol=2e-4)


def test_frames_of_a_config_uses_its_urdf_home_pose_and_locked_joints(capsys):
    import tomllib

    config = MODELS / "srs_gripper7.toml"
    home = tomllib.loads(config.read_text())["robot"]["home_q_rad"]
    of_config = frames_json([str(config)], capsys)
    of_urdf = frames_json([str(NEW_ARM_URDF), *LOCK_FINGERS, "--home-q-rad", ",".join(map(str, home))], capsys)
    assert of_config["home_q_rad"] == pytest.approx(home)
    assert {k: v for k, v in of_config.items() if k != "urdf"} == {k: v for k, v in of_urdf.items() if k != "urdf"}


def test_frames_of_an_arm_with_extra_joints_says_to_lock_them(capsys):
    code, _, err = run_cli(["config", "frames", "slave", str(NEW_ARM_URDF)], capsys)
    assert code == 2
    assert "9 movable joints" in err and "gripper_finger_left_joint" in err and "--lock NAME=VALUE" in err


def test_frames_refuses_a_bad_option_naming_it(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["config", "frames", "slave", str(NEW_ARM_URDF), "--lock", "finger"])
    assert exc.value.code == 2 and "'finger': expected JOINT=RAD" in capsys.readouterr().err
    code, _, err = run_cli(["config", "frames", "slave", str(NEW_ARM_URDF), *LOCK_FINGERS,
                            "--home-q-rad", "0,0,0"], capsys)
    assert code == 2 and "--home-q-rad: 3 values found, 7 wanted" in err
    no_urdf = tmp_path / "arm.toml"
    no_urdf.write_text('[robot]\nshoulder_frame = "s"\n')
    code, _, err = run_cli(["config", "frames", "slave", str(no_urdf)], capsys)
    assert code == 2 and "missing key robot.urdf" in err
    code, _, err = run_cli(["config", "frames", "slave", "no/such.urdf"], capsys)
    assert code == 2 and f"{Path.cwd() / 'no/such.urdf'}: no such URDF file" in err


# --- every command's options -------------------------------------------------------------------------------


def all_parsers(parser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from all_parsers(sub)


def test_every_option_of_every_command_has_a_help_line_naming_its_default():
    missing = []
    for parser in all_parsers(cli.build_parser()):
        for action in parser._actions:
            if not action.option_strings or isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
                continue
            if not action.help or "default" not in action.help:
                missing.append(f"{parser.prog} {action.option_strings[0]}")
    assert missing == []


def test_version_prints_the_installed_version(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"teleop {version('teleop')}"


def test_the_shipped_defaults_are_found_from_any_working_directory(tmp_path, monkeypatch, capsys):
    for path in (DEFAULT_MASTER_CONFIG, DEFAULT_SLAVE_CONFIG, DEFAULT_SIM_CONFIG):
        assert path.is_absolute() and path.is_file()
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli(["sim", "free-space", "--duration", "0.05", "--no-recording", "--processes", "1",
                              "--out", str(tmp_path / "run"), "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["sim_time_s"] == 0.05


def test_a_missing_config_names_the_file_looked_for(tmp_path, capsys):
    code, _, err = run_cli(["sim", "free-space", "--slave", "nowhere/slave.toml"], capsys)
    assert code == 2 and f"{Path.cwd() / 'nowhere/slave.toml'}: no such config file" in err
