"""The video config: the shipped file loads, a bad key or value is named with what is allowed, and a config
written back as TOML loads to the same object."""

import dataclasses
import tomllib

import pytest

from teleop.drivers.video_config import build_video_config, video_config_toml
from teleop.errors import ConfigError
from teleop.rt.commands.video import DEFAULT_VIDEO_CONFIG
from teleop.rt.config import read_toml


def shipped() -> dict:
    return read_toml(DEFAULT_VIDEO_CONFIG)


def test_the_shipped_config_has_a_left_and_a_right_stream_on_distinct_ports():
    cfg = build_video_config(shipped(), DEFAULT_VIDEO_CONFIG)
    assert [s.name for s in cfg.streams] == ["left", "right"]
    assert len({s.port for s in cfg.streams}) == 2


def test_toml_round_trip():
    cfg = build_video_config(shipped(), DEFAULT_VIDEO_CONFIG)
    other = dataclasses.replace(cfg, display="none", streams=(
        dataclasses.replace(cfg.streams[0], codec="mjpeg", source="v4l2", device="/dev/video3", jpeg_quality=60),))
    for c in (cfg, other):
        assert build_video_config(tomllib.loads(video_config_toml(c)), "x.toml") == c


def _with(path: str, value):
    table = shipped()
    *heads, last = path.split(".")
    node = table
    for h in heads:
        node = node[int(h)] if h.isdigit() else node[h]
    node[last] = value
    return table


@pytest.mark.parametrize("path, value, words", [
    ("streams.0.codec", "vp8", ["streams[0].codec", "'vp8'", "'h264'", "'mjpeg'"]),
    ("streams.1.fps", 0, ["streams[1].fps", "0", ">= 1"]),
    ("streams.0.port", 70000, ["streams[0].port", "70000", "<= 65535"]),
    ("streams.0.width", 641, ["width", "641", "even"]),
    ("streams.0.name", "left eye", ["name", "'left eye'", "letters, digits"]),
    ("streams.0.source", "usb", ["streams[0].source", "'usb'", "'v4l2'"]),
    ("streams.1.port", 47200, ["streams[1].port", "47200", "'left'"]),
    ("streams.1.name", "left", ["streams[1].name", "'left'", "streams[0]"]),
    ("display", "hmd", ["display", "'hmd'", "'side_by_side'"]),
    ("jitter_latency_ms", -1, ["jitter_latency_ms", "-1", ">= 0"]),
    ("receiver_host", "no-such-host.invalid", ["receiver_host", "no-such-host.invalid", "cannot resolve"]),
    ("streams.0.bitrate", 4000, ["unknown key streams[0].bitrate", "bitrate_kbps"]),
])
def test_a_bad_value_is_named_with_the_key_the_value_and_what_is_allowed(path, value, words):
    with pytest.raises(ConfigError) as err:
        build_video_config(_with(path, value), "video.toml")
    text = str(err.value)
    assert text.startswith("video.toml: ")
    for w in words:
        assert w in text, text


def test_no_streams_is_refused():
    table = shipped()
    table["streams"] = []
    with pytest.raises(ConfigError, match="streams: expected at least 1"):
        build_video_config(table, "video.toml")
