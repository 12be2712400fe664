"""The folders and files a command writes its results to (--out): checked and created before the work starts,
so that a path that cannot be written is a ConfigError naming the option and the path at once, not a traceback
after minutes of simulation. Every OSError of looking the path up or creating it (a name too long, a permission,
a read-only file system, a file where a folder should be) is such an error, with the system's reason."""

from __future__ import annotations

import errno
import os
from pathlib import Path

from teleop.errors import ConfigError

SHOWN_CHARS = 120  # a path longer than this is shown shortened: the error stays one readable line
SHOWN_NAME_CHARS = 40  # and within it each longer name, so that its folders still show


def shown(path: Path | str) -> str:
    """`path` for an error message: whole, or when long each long name (then the whole) as its start and end
    around an ellipsis, with the length of the path given."""
    text = str(path)
    if len(text) <= SHOWN_CHARS:
        return text
    short = "/".join(p if len(p) <= SHOWN_NAME_CHARS else f"{p[:20]}...{p[-12:]}" for p in text.split("/"))
    if len(short) > SHOWN_CHARS:
        short = f"{short[:60]}...{short[-40:]}"
    return f"{short} ({len(text)} characters)"


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _folder_problem(path: Path) -> str | None:
    """Why `path` cannot be a folder to write into (created with its parents if missing), or None."""
    try:
        if path.exists() and not path.is_dir():
            return "is a file, not a folder"
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot be created ({_reason(exc)})"
    if not os.access(path, os.W_OK | os.X_OK):
        return f"is not writable ({_why_not_writable(path)})"
    return None


def _why_not_writable(path: Path) -> str:
    """The system's reason for a folder access() refuses: a read-only mount, else the permission bits."""
    try:
        read_only = bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        read_only = False
    return os.strerror(errno.EROFS if read_only else errno.EACCES)


def _file_problem(path: Path) -> str | None:
    """Why the file `path` (its folder there) cannot be written, or None. A missing file is created and removed
    again, an existing one opened for writing (not truncated): only that shows what the permission bits do not
    (root on /proc, a read-only mount, a name too long for the file system)."""
    what = "created"
    try:
        if path.is_file():
            what = "written"
            os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
        elif path.exists():  # a device or a pipe: opening it could block or act
            return None if os.access(path, os.W_OK) else f"is not writable ({_why_not_writable(path.parent)})"
        else:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
            os.unlink(path)
    except OSError as exc:
        return f"cannot be {what} ({_reason(exc)})"
    return None


def same_file(a: Path | str, b: Path | str) -> bool:
    """Whether `a` and `b` are one file (a link or another spelling of the path included)."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them missing (or not to be looked up): the same only as the same path
        try:
            return Path(a).resolve() == Path(b).resolve()
        except OSError:
            return False


def not_an_input(path: Path | str, option: str, inputs: dict[str, Path | str | None]) -> None:
    """ConfigError when the output `path` is one of the run's input files (inputs: what each is -> its path):
    a result never replaces what it was made from."""
    for what, given in inputs.items():
        if given is not None and same_file(path, given):
            raise ConfigError(f"{option} {shown(path)}: is {what} ({shown(given)}), which this run reads; give "
                              "another file to write")


def output_folder(path: Path | str, option: str = "--out") -> Path:
    """`path` as a folder that exists and can be written to (created with its parents if missing)."""
    path = Path(path)
    problem = _folder_problem(path)
    if problem is not None:
        raise ConfigError(f"{option} {shown(path)}: {problem}; give a folder to write the results into")
    return path


def output_file(path: Path | str, option: str = "--out") -> Path:
    """`path` as a file that can be written: not a folder, its folder created if missing."""
    path = Path(path)
    try:
        is_dir = path.is_dir()
    except OSError as exc:  # a name too long, a component that is a file, ...
        raise ConfigError(f"{option} {shown(path)}: cannot be created ({_reason(exc)})") from None
    if is_dir:
        raise ConfigError(f"{option} {shown(path)}: is a folder; give the path of the file to write")
    problem = _folder_problem(path.parent)
    if problem is not None:
        raise ConfigError(f"{option} {shown(path)}: its folder {shown(path.parent)} {problem}")
    problem = _file_problem(path)
    if problem is not None:
        raise ConfigError(f"{option} {shown(path)}: {problem}")
    return path


def output_figure(path: Path | str, option: str = "--out") -> Path:
    """output_file() of a plot: its suffix must be a format matplotlib writes (png, pdf, svg, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    path = Path(path)
    formats = FigureCanvasBase.get_supported_filetypes()
    if path.suffix.lstrip(".").lower() not in formats:
        raise ConfigError(f"{option} {shown(path)}: {path.suffix or 'no suffix'} is not a figure format; allowed "
                          + ", ".join(f".{f}" for f in sorted(formats)))
    return output_file(path, option)
