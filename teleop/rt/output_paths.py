"""The folders and files a command writes its results to (--out): checked and created before the work starts,
so that a path that cannot be written is a ConfigError naming the option and the path at once, not a traceback
after minutes of simulation."""

from __future__ import annotations

import os
from pathlib import Path

from teleop.errors import ConfigError


def _folder_problem(path: Path) -> str | None:
    """Why `path` cannot be a folder to write into (created with its parents if missing), or None."""
    if path.exists() and not path.is_dir():
        return "is a file, not a folder"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot be created ({exc.strerror or exc})"
    if not os.access(path, os.W_OK | os.X_OK):
        return "is not writable"
    return None


def output_folder(path: Path | str, option: str = "--out") -> Path:
    """`path` as a folder that exists and can be written to (created with its parents if missing)."""
    path = Path(path)
    problem = _folder_problem(path)
    if problem is not None:
        raise ConfigError(f"{option} {path}: {problem}; give a folder to write the results into")
    return path


def output_file(path: Path | str, option: str = "--out") -> Path:
    """`path` as a file that can be written: not a folder, its folder created if missing."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{option} {path}: is a folder; give the path of the file to write")
    problem = _folder_problem(path.parent)
    if problem is not None:
        raise ConfigError(f"{option} {path}: its folder {path.parent} {problem}")
    return path


def output_figure(path: Path | str, option: str = "--out") -> Path:
    """output_file() of a plot: its suffix must be a format matplotlib writes (png, pdf, svg, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    path = output_file(path, option)
    formats = FigureCanvasBase.get_supported_filetypes()
    if path.suffix.lstrip(".").lower() not in formats:
        raise ConfigError(f"{option} {path}: {path.suffix or 'no suffix'} is not a figure format; allowed "
                          + ", ".join(f".{f}" for f in sorted(formats)))
    return path
