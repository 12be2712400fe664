"""Shared by the video tests: whether GStreamer is here (asked of a child), a worker process for the tests that
use GStreamer's own parser, and configs of test sources on loopback.

GStreamer never loads into the test process itself: with it loaded, a later import of matplotlib crashes the
interpreter (teleop/rt/video_gst.py), and later tests import matplotlib.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import subprocess
import sys
from pathlib import Path

import pytest

from teleop.drivers.video_config import StreamConfig, VideoConfig, video_config_toml

ROOT = Path(__file__).resolve().parents[1]


@functools.cache
def _gstreamer_problem() -> str | None:
    from teleop.errors import HardwareError
    from teleop.rt.video_gst import find_missing_elements

    try:
        find_missing_elements([])
    except HardwareError as exc:
        return str(exc)
    return None


def gst_or_skip() -> None:
    """Skip the test, with what to install, only where GStreamer cannot be loaded at all."""
    problem = _gstreamer_problem()
    if problem is not None:
        pytest.skip(f"GStreamer cannot be loaded here ({problem}); .ci/run installs it")


def loopback_config(ports, codecs=("h264", "mjpeg"), **stream_fields) -> VideoConfig:
    """Small test-source streams ("left", "right", ...) to 127.0.0.1 on `ports`, decoded without a window, every
    frame shown however late (the counts are then the pipeline's)."""
    names = ["left", "right", "third"]
    streams = tuple(StreamConfig(name=names[i], codec=c, port=p, width=320, height=240, fps=30, **stream_fields)
                    for i, (c, p) in enumerate(zip(codecs, ports)))
    return VideoConfig(receiver_host="127.0.0.1", bind_host="127.0.0.1", display="none", max_frame_age_ms=0,
                       streams=streams)


def write_config(cfg: VideoConfig, path: Path, **changes) -> Path:
    path.write_text(video_config_toml(dataclasses.replace(cfg, **changes)))
    return path


# --- run in a child interpreter (in_gst_child): JSON data in and out ----------------------------------------


def in_gst_child(name: str, *args):
    """`name(*args)` of tests/video_gst_checks.py, run in a fresh interpreter that loads GStreamer; its JSON result."""
    code = ("import json, sys; from tests import video_gst_checks as h; "
            "print(json.dumps(getattr(h, sys.argv[1])(*json.loads(sys.argv[2]))))")
    out = subprocess.run([sys.executable, "-c", code, name, json.dumps(args)], capture_output=True, text=True,
                         timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)
