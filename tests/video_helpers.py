"""Shared by the video tests: GStreamer or a skip saying why, and configs of test sources on loopback."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from teleop.drivers.video_config import StreamConfig, VideoConfig, video_config_toml


def gst_or_skip():
    """The initialised Gst module; the test is skipped, with what to install, only where it cannot be loaded."""
    from teleop.errors import HardwareError
    from teleop.rt.video_gst import gst

    try:
        return gst()
    except HardwareError as exc:
        pytest.skip(f"GStreamer cannot be loaded here ({exc}); .ci/run installs it")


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
