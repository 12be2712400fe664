"""The video config (config/video.toml): the slave's camera streams to the master's HMD, and how the master shows
them. Validated once at load; the sender and the receiver read the same file, so they cannot disagree about a
stream's codec or port.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from teleop.errors import ConfigError
from teleop.schema import build, spec


@dataclass(frozen=True, kw_only=True)
class StreamConfig:
    name: str = spec(doc="the stream's name in reports and element names: letters, digits, '_'")
    source: Literal["test", "v4l2"] = spec("test", doc="'test': GStreamer's videotestsrc; 'v4l2': a camera at device")
    device: str = spec("/dev/video0", doc="the camera's V4L2 device (source = 'v4l2')")
    width: int = spec(640, ge=16, le=4096, doc="image width [px]")
    height: int = spec(480, ge=16, le=4096, doc="image height [px]")
    fps: int = spec(30, ge=1, le=240, doc="frames per second")
    codec: Literal["h264", "mjpeg"] = spec("h264", doc="'h264': x264 zero-latency, no B-frames; 'mjpeg': intra only")
    bitrate_kbps: int = spec(4000, ge=100, le=100000, doc="H.264 target bitrate [kbit/s]")
    key_int_frames: int = spec(15, ge=1, le=600, doc="H.264 frames between key frames (recovery after a loss)")
    jpeg_quality: int = spec(85, ge=1, le=100, doc="MJPEG quality")
    port: int = spec(ge=1, le=65535, doc="UDP port of the stream at the receiver")

    def __post_init__(self):
        if not self.name.replace("_", "").isalnum() or not self.name.isascii():
            raise ValueError(f"name = {self.name!r}: allowed letters, digits and '_'")
        if self.width % 2 or self.height % 2:
            raise ValueError(f"width x height = {self.width} x {self.height}: allowed even sizes (4:2:0 chroma)")


@dataclass(frozen=True, kw_only=True)
class VideoConfig:
    receiver_host: str = spec(doc="host the sender sends to (the master PC)")
    bind_host: str = spec("0.0.0.0", doc="address the receiver listens on (0.0.0.0: every interface)")
    jitter_latency_ms: int = spec(20, ge=0, le=1000,
                                  doc="the receiver's RTP jitter buffer [ms]: late packets beyond it are dropped")
    max_frame_age_ms: int = spec(250, ge=0, le=10000,
                                 doc="frames older than this at the display are dropped (counted): after a stall the "
                                     "operator sees the present, not a burst of the past [ms]; 0: show every frame")
    display: Literal["none", "window", "side_by_side"] = spec(
        "side_by_side", doc="'window': one per stream (eye); 'side_by_side': one window, streams left to right "
                            "(an HMD's extended desktop); 'none': decode only (tests, benchmarks)")
    video_sink: Literal["autovideosink", "xvimagesink", "ximagesink", "glimagesink", "waylandsink", "kmssink",
                        "fakesink"] = spec("autovideosink", doc="GStreamer element that shows the windows")
    streams: tuple[StreamConfig, ...] = spec(min_length=1, doc="the camera streams, [[streams]] tables")

    def __post_init__(self):
        names = [s.name for s in self.streams]
        for i, s in enumerate(self.streams):
            if s.name in names[:i]:
                raise ValueError(f"streams[{i}].name = {s.name!r}: used by streams[{names.index(s.name)}]; "
                                 "allowed a name no other stream has")
            ports = [t.port for t in self.streams[:i]]
            if s.port in ports:
                raise ValueError(f"streams[{i}].port = {s.port}: used by stream {self.streams[ports.index(s.port)].name!r}; "
                                 "allowed a port no other stream has")

    def stream(self, name: str) -> StreamConfig:
        for s in self.streams:
            if s.name == name:
                return s
        raise ConfigError(f"stream = {name!r}: allowed {', '.join(repr(s.name) for s in self.streams)}")


def build_video_config(table: dict, path: Path | str) -> VideoConfig:
    """The validated video config of `table`, read from `path`; hosts must resolve. ConfigError names the key."""
    cfg = build(VideoConfig, table, str(path))
    for key in ("receiver_host", "bind_host"):
        host = getattr(cfg, key)
        try:
            socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise ConfigError(f"{path}: {key} = {host!r}: cannot resolve host ({exc.strerror}); allowed an IPv4 "
                              "address or a name that resolves") from None
    return cfg


def video_config_toml(cfg: VideoConfig) -> str:
    """`cfg` as the TOML text that loads back to it (the benchmark and the tests write configs with it)."""
    def value(v) -> str:
        return f'"{v}"' if isinstance(v, str) else str(v)

    lines = [f"{k} = {value(getattr(cfg, k))}"
             for k in ("receiver_host", "bind_host", "jitter_latency_ms", "max_frame_age_ms", "display", "video_sink")]
    for s in cfg.streams:
        lines += ["", "[[streams]]", *(f"{k} = {value(getattr(s, k))}" for k in StreamConfig.__dataclass_fields__)]
    return "\n".join(lines) + "\n"
