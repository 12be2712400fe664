"""Loading the TOML configs of both sides into typed, frozen objects, once, at start-up.

Loading a side's config also loads its model and checks the two together (the URDF's inertias and limits,
the joints, the frames, the drives, and for the slave the home pose): what would fail later fails here, with
the file and the key. What is merely odd comes back as warnings (pass a list to collect them).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from teleop.controllers.drive_checks import drive_warnings
from teleop.controllers.master_params import MasterConfig
from teleop.controllers.robot_model import resolve_urdf_path
from teleop.controllers.slave_params import SlaveConfig
from teleop.errors import ConfigError, ModelError
from teleop.schema import build
from teleop.toml_file import read_toml_file


# the shipped configs beside the package (the clone's config/), the default of every command wherever it runs
SHIPPED_CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
DEFAULT_MASTER_CONFIG = SHIPPED_CONFIG_DIR / "master.toml"
DEFAULT_SLAVE_CONFIG = SHIPPED_CONFIG_DIR / "slave.toml"
DEFAULT_SIM_CONFIG = SHIPPED_CONFIG_DIR / "sim.toml"
DEFAULT_LINK_CONFIG = SHIPPED_CONFIG_DIR / "link.toml"


def read_toml(path: Path) -> dict:
    """The TOML file as a dict; a file missing, unreadable or not TOML is a ConfigError naming the file."""
    path = Path(path)
    shipped = " (the shipped default: install from a clone, or give the file's path)" if (
        path.parent == SHIPPED_CONFIG_DIR) else ""
    return read_toml_file(path, shipped)


def _with_resolved_urdf(cfg, path: Path):
    try:
        urdf = resolve_urdf_path(cfg.robot.urdf, path.parent)
    except ModelError as exc:
        raise ConfigError(f"{path}: robot.urdf = {cfg.robot.urdf!r}: {exc}") from None
    return dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, urdf=str(urdf)))


def load_master_config(path: Path | str, table: dict | None = None, warnings: list | None = None) -> MasterConfig:
    """Validated master config from `path` (or from `table`, already read and overridden, named `path`), checked
    against its model; `warnings`, if given, receives what the check found odd but allowed."""
    from teleop.controllers.models import master_model

    path = Path(path)
    cfg = _with_resolved_urdf(build(MasterConfig, read_toml(path) if table is None else table, str(path)), path)
    model = _model_or_config_error(master_model, cfg, path)
    if warnings is not None:
        warnings.extend([*model.warnings, *drive_warnings(cfg.robot.joints)])
    return cfg


def load_slave_config(path: Path | str, table: dict | None = None, warnings: list | None = None) -> SlaveConfig:
    """Validated slave config from `path` (or from `table`, already read and overridden, named `path`), checked
    against its model, the home pose included (teleop.controllers.home_pose); `warnings` as for the master."""
    from teleop.controllers.models import slave_model

    path = Path(path)
    cfg = _with_resolved_urdf(build(SlaveConfig, read_toml(path) if table is None else table, str(path)), path)
    model = _model_or_config_error(slave_model, cfg, path)
    gains = _check_home_pose(cfg, model, path)
    if warnings is not None:
        warnings.extend([*model.warnings, *drive_warnings(cfg.robot.joints), *gains])
    return cfg


def _model_or_config_error(make, cfg, path: Path):
    try:
        return make(cfg)
    except ModelError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def _check_home_pose(cfg: SlaveConfig, model, path: Path) -> list[str]:
    """ConfigError, in one line with what to set, when the home pose (given or default) is singular; else the
    warnings about the gains at that pose (teleop.controllers.gain_checks)."""
    from teleop.controllers.gain_checks import damping_step_warning, safe_state_damping_warning
    from teleop.controllers.home_pose import default_home_q, home_pose_problem, suggest_home_q
    from teleop.controllers.safe_state import hold_damping
    from teleop.controllers.slave_kinematics import SlaveKinematics

    kin = SlaveKinematics(model, cfg.swivel)
    given = cfg.robot.home_q_rad is not None
    q = np.array(cfg.robot.home_q_rad) if given else default_home_q(kin.q_min, kin.q_max)
    threshold = cfg.configuration_control.singular_value_threshold
    why = home_pose_problem(kin, q, threshold)
    if why is None:
        names = tuple(j.name for j in cfg.robot.joints)
        period_s = cfg.loop.period_ns * 1e-9
        gains = damping_step_warning(model.model, q, kin.evaluate(q).jacobian, cfg.stiffness_control.damping,
                                     period_s, names)
        s = cfg.safe_state  # the hold's damping per joint as the core sets it at a pose (safe_state.hold_damping)
        damping = hold_damping(model.mass_matrix(q), period_s, s.damping_n_m_s_per_rad,
                               s.stiffness_n_m_per_rad, s.damping_ratio)
        safe = safe_state_damping_warning(model.model, q, damping, period_s, names)
        return [w for w in (gains, safe) if w is not None]
    which = "robot.home_q_rad" if given else "the default home pose (no robot.home_q_rad: the middle of every joint range)"
    suggestion = suggest_home_q(kin, q, threshold)
    hint = (f"set robot.home_q_rad = [{', '.join(f'{v:.4g}' for v in suggestion)}] or another pose with the elbow bent"
            if suggestion is not None else "set robot.home_q_rad to a pose with the elbow bent")
    raise ConfigError(f"{path}: {which} = [{', '.join(f'{v:.4g}' for v in q)}] is singular for configuration "
                      f"control: {why}; {hint}")


def load_link_config(path: Path | str):
    """Validated link config (addresses, key file) from `path`."""
    from teleop.link.config import build_link_config

    return build_link_config(read_toml(Path(path)), path)
