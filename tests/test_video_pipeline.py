"""The pipeline descriptions, checked by GStreamer itself (in a child interpreter): each parses for every codec and
display, names every element it uses (so a missing one is reported with its Debian package), and has the
low-latency settings."""

import pytest

from teleop.drivers.video_pipeline import DEBIAN_PACKAGE, receiver_description, sender_description
from teleop.rt.video_gst import missing_elements_error
from tests import video_gst_checks
from tests.video_helpers import gst_or_skip, in_gst_child, loopback_config

DISPLAYS = ("none", "window", "side_by_side")


@pytest.fixture
def gstreamer():
    """Runs a function of tests/video_gst_checks.py in a child interpreter that loads GStreamer."""
    gst_or_skip()
    return lambda fn, *args: in_gst_child(fn.__name__, *args)


CODECS = [("h264", "h264"), ("mjpeg", "mjpeg"), ("h264", "mjpeg")]


def descriptions(codecs, display):
    cfg = loopback_config((47000, 47002), codecs)
    return sender_description(cfg), receiver_description(cfg, display)


@pytest.fixture(scope="module")
def factories_of():
    """description text -> the factories GStreamer made of it, for every case below, parsed in one child."""
    gst_or_skip()
    texts = [d.text for codecs in CODECS for display in DISPLAYS for d in descriptions(codecs, display)]
    return dict(zip(texts, in_gst_child("parsed_factories_each", texts)))


@pytest.mark.parametrize("codecs", CODECS)
@pytest.mark.parametrize("display", DISPLAYS)
def test_each_description_parses_and_lists_exactly_the_elements_it_uses(factories_of, codecs, display):
    for desc in descriptions(codecs, display):
        assert factories_of[desc.text] == sorted(desc.elements)
        assert all(e in DEBIAN_PACKAGE for e in desc.elements)


def test_the_low_latency_settings_are_what_gstreamer_runs(gstreamer):
    cfg = loopback_config((47000, 47002), ("h264", "mjpeg"))
    sender = gstreamer(video_gst_checks.parsed_properties, sender_description(cfg).text, {
        "x264enc": ["bframes", "key-int-max", "tune"], "rtph264pay": ["timestamp-offset"],
        "rtpjpegpay": ["timestamp-offset"], "udpsink": ["sync", "host"]})
    (x264,) = sender["x264enc"]
    assert x264["bframes"] == "0" and x264["key-int-max"] == str(cfg.streams[0].key_int_frames)
    assert "zerolatency" in x264["tune"].split("|")
    for pay in sender["rtph264pay"] + sender["rtpjpegpay"]:
        assert pay["timestamp-offset"] == "0"  # the RTP timestamp is the capture time
    assert all(s == {"sync": "False", "host": "127.0.0.1"} for s in sender["udpsink"])
    receiver = gstreamer(video_gst_checks.parsed_properties, receiver_description(cfg).text,
                         {"rtpjitterbuffer": ["latency", "drop-on-latency"], "avdec_h264": ["output-corrupt"]})
    assert receiver["rtpjitterbuffer"] == [{"latency": "20", "drop-on-latency": "True"}] * 2
    assert receiver["avdec_h264"] == [{"output-corrupt": "False"}]


def test_the_side_by_side_window_puts_the_streams_left_to_right(gstreamer):
    cfg = loopback_config((47000, 47002), ("h264", "h264"))
    assert gstreamer(video_gst_checks.mixer_xpos, receiver_description(cfg, "side_by_side").text) == \
        [0, cfg.streams[0].width]


def test_a_missing_element_is_named_with_its_debian_package():
    text = str(missing_elements_error(["x264enc", "avdec_h264"], DEBIAN_PACKAGE))
    assert "x264enc (gstreamer1.0-plugins-ugly)" in text and "avdec_h264 (gstreamer1.0-libav)" in text
    assert "apt-get install gstreamer1.0-libav gstreamer1.0-plugins-ugly" in text
