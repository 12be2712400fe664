"""Reading a TOML file given on the command line or named in another file: every way it can fail (missing, a
folder, unreadable, not UTF-8, not TOML) is a ConfigError naming the file, never a traceback."""

from __future__ import annotations

import tomllib
from pathlib import Path

from teleop.errors import ConfigError


def read_toml_file(path: Path | str, missing_hint: str = "") -> dict:
    """The TOML file at `path` as a dict; ConfigError naming the file and what is wrong with it (missing_hint is
    appended to the message of a file that does not exist)."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path.resolve()}: no such config file{missing_hint}") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder; give the path of a .toml config file") from None
    except OSError as exc:  # a permission, or a file the system cannot read
        raise ConfigError(f"{path}: cannot read the config file ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file (TOML is UTF-8, this file is not)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
