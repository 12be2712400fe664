"""Loading the TOML configs of both sides into typed, frozen objects, once, at start-up."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

from teleop.controllers.master_params import MasterConfig
from teleop.controllers.robot_model import resolve_urdf_path
from teleop.controllers.slave_params import SlaveConfig
from teleop.errors import ConfigError, ModelError
from teleop.schema import build


# the shipped configs, relative to the working directory (a clone's root), the default of every command
DEFAULT_MASTER_CONFIG = Path("config/master.toml")
DEFAULT_SLAVE_CONFIG = Path("config/slave.toml")
DEFAULT_SIM_CONFIG = Path("config/sim.toml")
DEFAULT_LINK_CONFIG = Path("config/link.toml")


def read_toml(path: Path) -> dict:
    """The TOML file as a dict; a missing file or a syntax error is a ConfigError naming the file."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def _with_resolved_urdf(cfg, path: Path):
    try:
        urdf = resolve_urdf_path(cfg.robot.urdf, path.parent)
    except ModelError as exc:
        raise ConfigError(f"{path}: robot.urdf = {cfg.robot.urdf!r}: {exc}") from None
    return dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, urdf=str(urdf)))


def load_master_config(path: Path | str, table: dict | None = None) -> MasterConfig:
    """Validated master config from `path` (or from `table`, already read and overridden, named `path`)."""
    path = Path(path)
    cfg = build(MasterConfig, read_toml(path) if table is None else table, str(path))
    return _with_resolved_urdf(cfg, path)


def load_slave_config(path: Path | str, table: dict | None = None) -> SlaveConfig:
    """Validated slave config from `path` (or from `table`, already read and overridden, named `path`)."""
    path = Path(path)
    cfg = build(SlaveConfig, read_toml(path) if table is None else table, str(path))
    return _with_resolved_urdf(cfg, path)


def load_link_config(path: Path | str):
    """Validated link config (addresses, key file, loss policy) from `path`."""
    from teleop.link.config import build_link_config

    return build_link_config(read_toml(Path(path)), path)
