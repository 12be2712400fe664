"""The pipeline descriptions, checked by GStreamer itself: each parses for every codec and display, names every
element it uses (so a missing one is reported with its Debian package), and has the low-latency settings."""

import pytest

from teleop.drivers.video_pipeline import DEBIAN_PACKAGE, receiver_description, sender_description
from teleop.rt.video_gst import missing_elements_error
from tests.video_helpers import gst_or_skip, loopback_config

DISPLAYS = ("none", "window", "side_by_side")


def factories(Gst, bin_):
    """The factory names of the elements of `bin_` (not inside autovideosink, whose child is chosen at start)."""
    names = set()
    it = bin_.iterate_elements()
    while True:
        ok, element = it.next()
        if ok != Gst.IteratorResult.OK:
            break
        names.add(element.get_factory().get_name())
    return names


@pytest.mark.parametrize("codecs", [("h264", "h264"), ("mjpeg", "mjpeg"), ("h264", "mjpeg")])
@pytest.mark.parametrize("display", DISPLAYS)
def test_each_description_parses_and_lists_exactly_the_elements_it_uses(codecs, display):
    Gst = gst_or_skip()
    cfg = loopback_config((47000, 47002), codecs)
    for desc in (sender_description(cfg), receiver_description(cfg, display)):
        pipeline = Gst.parse_launch(desc.text)
        assert factories(Gst, pipeline) == set(desc.elements)
        assert all(e in DEBIAN_PACKAGE for e in desc.elements)


def test_the_low_latency_settings_are_what_gstreamer_runs():
    Gst = gst_or_skip()
    cfg = loopback_config((47000, 47002), ("h264", "mjpeg"))
    sender = Gst.parse_launch(sender_description(cfg).text)
    by_factory = {}
    it = sender.iterate_elements()
    while (r := it.next())[0] == Gst.IteratorResult.OK:
        by_factory.setdefault(r[1].get_factory().get_name(), []).append(r[1])
    (x264,) = by_factory["x264enc"]
    assert x264.get_property("bframes") == 0 and x264.get_property("key-int-max") == cfg.streams[0].key_int_frames
    assert "zerolatency" in x264.get_property("tune").value_nicks
    for pay in by_factory["rtph264pay"] + by_factory["rtpjpegpay"]:
        assert pay.get_property("timestamp-offset") == 0  # the RTP timestamp is the capture time
    for sink in by_factory["udpsink"]:
        assert sink.get_property("sync") is False and sink.get_property("host") == "127.0.0.1"
    receiver = Gst.parse_launch(receiver_description(cfg).text)
    jitter = receiver.get_by_name("jitter_left")
    assert jitter.get_property("latency") == 20 and jitter.get_property("drop-on-latency") is True


def test_the_side_by_side_window_puts_the_streams_left_to_right():
    Gst = gst_or_skip()
    cfg = loopback_config((47000, 47002), ("h264", "h264"))
    mix = Gst.parse_launch(receiver_description(cfg, "side_by_side").text).get_by_name("mix")
    xs = sorted(pad.get_property("xpos") for pad in mix.sinkpads)
    assert xs == [0, cfg.streams[0].width]


def test_a_missing_element_is_named_with_its_debian_package():
    text = str(missing_elements_error(["x264enc", "avdec_h264"], DEBIAN_PACKAGE))
    assert "x264enc (gstreamer1.0-plugins-ugly)" in text and "avdec_h264 (gstreamer1.0-libav)" in text
    assert "apt-get install gstreamer1.0-libav gstreamer1.0-plugins-ugly" in text
