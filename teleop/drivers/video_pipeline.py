"""GStreamer pipeline descriptions (gst-launch-1.0 syntax) of the video sender (slave: cameras -> RTP/UDP) and
receiver (master: RTP/UDP -> display), built from the video config, with the elements each one needs.

Low-latency choices: RTP over UDP, no RTCP or retransmission (a late frame is worth nothing); H.264 from x264
with tune=zerolatency (no look-ahead, no frame threads, no B-frames: a frame leaves the encoder as soon as it is
coded), a key frame every `key_int_frames` and SPS/PPS before each, so a receiver recovers within that many
frames after a loss or a late start; or MJPEG, every frame on its own. The receiver's jitter buffer holds
packets `jitter_latency_ms` at most and drops what comes later; the decoder drops frames it could not decode
whole (output-corrupt=false) rather than showing a broken image; the sinks do not wait for the clock
(sync=false): a frame is shown when decoded. Each stream's jitter buffer is named `jitter_<name>` and the
element each frame passes just before the display `shown_<name>`, for the receiver's probes; the sender's
UDP sinks `udpsink_<name>`.
"""

from __future__ import annotations

from dataclasses import dataclass

from teleop.drivers.video_config import StreamConfig, VideoConfig

MTU_BYTES = 1200  # RTP packets stay below any path MTU (1500 on Ethernet, less through tunnels)
RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024  # a key frame's burst of packets must fit while the decoder is busy
PAYLOAD_TYPE = {"h264": 96, "mjpeg": 26}  # 26 is JPEG's static type (RFC 3551); 96 the first dynamic one
ENCODING_NAME = {"h264": "H264", "mjpeg": "JPEG"}

# element -> the Debian package that has it, for the error when one is missing
DEBIAN_PACKAGE = {
    "videotestsrc": "gstreamer1.0-plugins-base", "videoconvert": "gstreamer1.0-plugins-base",
    "compositor": "gstreamer1.0-plugins-base", "ximagesink": "gstreamer1.0-x", "xvimagesink": "gstreamer1.0-x",
    "glimagesink": "gstreamer1.0-gl", "v4l2src": "gstreamer1.0-plugins-good", "udpsrc": "gstreamer1.0-plugins-good",
    "udpsink": "gstreamer1.0-plugins-good", "rtpjitterbuffer": "gstreamer1.0-plugins-good",
    "rtph264pay": "gstreamer1.0-plugins-good", "rtph264depay": "gstreamer1.0-plugins-good",
    "rtpjpegpay": "gstreamer1.0-plugins-good", "rtpjpegdepay": "gstreamer1.0-plugins-good",
    "jpegenc": "gstreamer1.0-plugins-good", "jpegdec": "gstreamer1.0-plugins-good",
    "autovideosink": "gstreamer1.0-plugins-good", "x264enc": "gstreamer1.0-plugins-ugly",
    "avdec_h264": "gstreamer1.0-libav", "waylandsink": "gstreamer1.0-plugins-bad", "kmssink": "gstreamer1.0-plugins-bad",
    "fakesink": "libgstreamer1.0-0", "identity": "libgstreamer1.0-0", "capsfilter": "libgstreamer1.0-0",
}


@dataclass(frozen=True)
class PipelineDescription:
    text: str  # for Gst.parse_launch, or gst-launch-1.0 after splitting
    elements: tuple[str, ...]  # the factory names it uses, each once

    def missing(self, have) -> list[str]:
        """The factory names for which `have(name)` is false."""
        return [e for e in self.elements if not have(e)]


class _Builder:
    def __init__(self):
        self.elements: list[str] = []

    def el(self, factory: str, **props) -> str:
        if factory not in self.elements:
            self.elements.append(factory)
        return " ".join([factory, *(f"{k.rstrip('_').replace('_', '-')}={_value(v)}" for k, v in props.items())])

    def caps(self, text: str) -> str:
        """A caps filter (`a ! video/x-raw,... ! b` in the description is a capsfilter element)."""
        if "capsfilter" not in self.elements:
            self.elements.append("capsfilter")
        return text

    def done(self, branches: list[str]) -> PipelineDescription:
        return PipelineDescription("  ".join(branches), tuple(self.elements))


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def _raw_caps(s: StreamConfig) -> str:
    return f"video/x-raw,width={s.width},height={s.height},framerate={s.fps}/1"


def sender_description(cfg: VideoConfig, host: str | None = None) -> PipelineDescription:
    """Every stream from its source to `host` (default: the config's receiver_host), one branch each."""
    b = _Builder()
    host = cfg.receiver_host if host is None else host
    branches = []
    for s in cfg.streams:
        if s.source == "test":  # stamped with the clock when made: the frame's "capture" time
            src = b.el("videotestsrc", name=f"src_{s.name}", is_live=True, do_timestamp=True, pattern="ball")
        else:  # v4l2src stamps each frame with the kernel's capture time
            src = b.el("v4l2src", name=f"src_{s.name}", device=s.device)
        if s.codec == "h264":
            enc = (b.el("x264enc", tune="zerolatency", speed_preset="ultrafast", bitrate=s.bitrate_kbps,
                        key_int_max=s.key_int_frames, bframes=0)
                   + " ! " + b.caps("video/x-h264,profile=constrained-baseline") + " ! "
                   + b.el("rtph264pay", pt=PAYLOAD_TYPE["h264"], mtu=MTU_BYTES, config_interval=-1,
                          timestamp_offset=0))
        else:
            enc = b.el("jpegenc", quality=s.jpeg_quality) + " ! " + b.el(
                "rtpjpegpay", pt=PAYLOAD_TYPE["mjpeg"], mtu=MTU_BYTES, timestamp_offset=0)
        branches.append(f"{src} ! {b.caps(_raw_caps(s))} ! {b.el('videoconvert')} ! {b.caps('video/x-raw,format=I420')} ! {enc} ! "
                        + b.el("udpsink", name=f"udpsink_{s.name}", host=host, port=s.port, sync=False, async_=False))
    return b.done(branches)


def receiver_description(cfg: VideoConfig, display: str | None = None) -> PipelineDescription:
    """Every stream from its UDP port to the display (default: the config's), one branch each; with
    'side_by_side' the branches meet in one compositor, left to right in the config's order."""
    b = _Builder()
    display = cfg.display if display is None else display
    branches = []
    x_px = 0
    mixer_pads = []
    for i, s in enumerate(cfg.streams):
        caps = (f'"application/x-rtp,media=video,clock-rate=90000,encoding-name={ENCODING_NAME[s.codec]},'
                f'payload={PAYLOAD_TYPE[s.codec]}"')
        depay_dec = (b.el("rtph264depay") + " ! " + b.el("avdec_h264", output_corrupt=False) if s.codec == "h264"
                     else b.el("rtpjpegdepay") + " ! " + b.el("jpegdec"))
        head = (b.el("udpsrc", address=cfg.bind_host, port=s.port, buffer_size=RECEIVE_BUFFER_BYTES, caps=caps)
                + " ! " + b.el("rtpjitterbuffer", name=f"jitter_{s.name}", latency=cfg.jitter_latency_ms,
                               drop_on_latency=True)
                + f" ! {depay_dec} ! " + b.el("videoconvert") + " ! " + b.el("identity", name=f"shown_{s.name}"))
        if display == "side_by_side":
            branches.append(f"{head} ! mix.sink_{i}")
            mixer_pads.append(f"sink_{i}::xpos={x_px}")
            x_px += s.width
        elif display == "window":
            branches.append(f"{head} ! " + b.el(cfg.video_sink, sync=False))
        else:
            branches.append(f"{head} ! " + b.el("fakesink", sync=False, async_=False))
    if display == "side_by_side":
        branches.append(" ".join([b.el("compositor", name="mix"), *mixer_pads])
                        + " ! " + b.el("videoconvert") + " ! " + b.el(cfg.video_sink, sync=False))
    return b.done(branches)
