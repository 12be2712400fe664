"""GStreamer for the video processes: the Python bindings (PyGObject), initialised once, and errors that say
what to install.

The bindings come from the venv when PyGObject is installed there (`pip install -e '.[video]'`, which builds it
from source and needs Debian's libgirepository1.0-dev, libcairo2-dev and pkg-config: 24 s of build here, 10 s of
packages), else from Debian's python3-gi, which a venv does not see: only its `gi` package is imported from
/usr/lib/python3/dist-packages (nothing else of that directory joins sys.path), and only when its compiled
module was built for this interpreter's ABI (Debian 12's python3 is 3.11: a venv made from it matches). Either
way GStreamer and its typelibs come from Debian (gir1.2-gstreamer-1.0, gir1.2-gst-plugins-base-1.0).

Loaded only in the video processes, never in a 1 kHz node nor in any process that does other work: with
GStreamer loaded first, importing matplotlib afterwards crashes the interpreter here (a segmentation fault in
matplotlib's font module, which bundles its own FreeType). So whoever only asks what is installed asks a child
(`find_missing_elements`, `python -m teleop.rt.video_gst ELEMENT...`).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import sysconfig
from pathlib import Path

from teleop.errors import HardwareError

DEBIAN_GI = Path("/usr/lib/python3/dist-packages/gi")
INSTALL_HINT = ("apt-get install python3-gi gir1.2-gstreamer-1.0 gir1.2-gst-plugins-base-1.0 gstreamer1.0-tools "
                "gstreamer1.0-plugins-base gstreamer1.0-plugins-good gstreamer1.0-plugins-bad "
                "gstreamer1.0-plugins-ugly gstreamer1.0-libav (or pip install PyGObject into the venv)")

_gst = None


def _import_debian_gi(gi_dir: Path):
    suffix = sysconfig.get_config_var("EXT_SUFFIX")  # e.g. .cpython-311-x86_64-linux-gnu.so
    if not (gi_dir / f"_gi{suffix}").exists():
        found = sorted(p.name for p in gi_dir.glob("_gi.*.so"))
        raise HardwareError(f"GStreamer's Python bindings: {gi_dir} has {', '.join(found) or 'no _gi module'}, "
                            f"not _gi{suffix} for Python {sys.version.split()[0]}; make the venv from Debian's "
                            f"python3, or pip install PyGObject into it")
    spec = importlib.util.spec_from_file_location("gi", gi_dir / "__init__.py", submodule_search_locations=[str(gi_dir)])
    module = importlib.util.module_from_spec(spec)
    sys.modules["gi"] = module
    try:
        spec.loader.exec_module(module)
    except ImportError as exc:
        del sys.modules["gi"]
        raise HardwareError(f"GStreamer's Python bindings at {gi_dir} do not load ({exc}); {INSTALL_HINT}") from None
    return module


def gst(debian_gi: Path = DEBIAN_GI):
    """The initialised `Gst` module; HardwareError naming what to install when the bindings or GStreamer are
    missing."""
    global _gst
    if _gst is not None:
        return _gst
    try:
        import gi
    except ImportError:
        if not debian_gi.is_dir():
            raise HardwareError(f"GStreamer's Python bindings (gi) are not installed; {INSTALL_HINT}") from None
        gi = _import_debian_gi(debian_gi)
    try:
        gi.require_version("Gst", "1.0")
        from gi.repository import Gst
    except (ValueError, ImportError) as exc:
        raise HardwareError(f"GStreamer 1.0 is not installed for Python ({exc}); {INSTALL_HINT}") from None
    Gst.init(None)
    _gst = Gst
    return Gst


def glib():
    """GLib (the main loop, signals, timers), once gst() has found the bindings."""
    gst()
    from gi.repository import GLib

    return GLib


def missing_elements_error(missing: list[str], packages: dict[str, str]) -> HardwareError:
    """The error for GStreamer elements that are not installed, naming each with its Debian package."""
    named = ", ".join(f"{e} ({packages.get(e, 'unknown package')})" for e in missing)
    wanted = sorted({packages[e] for e in missing if e in packages})
    return HardwareError(f"GStreamer element{'s' if len(missing) > 1 else ''} missing: {named}"
                         + (f"; apt-get install {' '.join(wanted)}" if wanted else "")
                         + " (gst-inspect-1.0 ELEMENT shows what is found)")


def find_missing_elements(names, env: dict | None = None, timeout_s: float = 60.0) -> list[str]:
    """The GStreamer elements of `names` not installed, asked of a child process (see the module's doc).
    HardwareError when GStreamer or its bindings cannot be loaded, with what to install."""
    out = subprocess.run([sys.executable, "-m", "teleop.rt.video_gst", *names], capture_output=True, text=True,
                         timeout=timeout_s, env=env)
    try:
        answer = json.loads(out.stdout)
    except ValueError:
        raise HardwareError(f"GStreamer's element lookup failed (exit {out.returncode}): "
                            f"{out.stderr.strip()[-500:] or 'no output'}") from None
    if answer.get("error"):
        raise HardwareError(answer["error"])
    return answer["missing"]


def _main(names: list[str]) -> int:
    try:
        Gst = gst()
    except HardwareError as exc:
        print(json.dumps({"error": str(exc)}))
        return 0
    print(json.dumps({"gstreamer": Gst.version_string(),
                      "missing": [n for n in names if Gst.ElementFactory.find(n) is None]}))
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
