"""`teleop bench video`: capture-to-display latency, lost frames and frame rate of every stream, on loopback.

The config's streams (their sizes, rates, codecs, bitrates), with GStreamer's test source for each camera, sent
to 127.0.0.1 on free ports and decoded without a window: a VideoReceiver and a VideoSender as two processes, as
on the robot. The latency of a frame is the receiver's CLOCK_REALTIME when the decoded frame reaches the display
element minus its capture time carried in the RTP timestamp (teleop.drivers.video_timestamp): source, encoder,
payloader, UDP, jitter buffer, depayloader, decoder and colour conversion; not the display's scan-out, which a
window adds (up to one refresh period plus the panel's own delay). The first second of each stream is left out
of the latency (encoder and decoder start-up) but not of the counts.
"""

from __future__ import annotations

import dataclasses
import socket
import tempfile
import time
from pathlib import Path

from teleop.drivers.video_config import VideoConfig, video_config_toml
from teleop.rt.progress import ProgressBar
from teleop.rt.video_manager import VideoReceiver, VideoSender

BUDGET_LATENCY_MS_P99 = 100.0  # DESIGN.md section 11
WARMUP_S = 1.0
DRAIN_S = 0.5  # after the sender stops, for the frames still in flight


def free_udp_ports(n: int, host: str = "127.0.0.1") -> list[int]:
    """`n` distinct UDP ports free on `host` now (the kernel's choice; another process could take one later)."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind((host, 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def loopback_config(cfg: VideoConfig, codec: str | None = None) -> VideoConfig:
    """`cfg` with test sources, on 127.0.0.1 and free ports, decoded without a window, no frame dropped for its
    age (optionally one codec for all)."""
    ports = free_udp_ports(len(cfg.streams))
    streams = tuple(dataclasses.replace(s, source="test", port=p, codec=codec or s.codec)
                    for s, p in zip(cfg.streams, ports))
    # every frame shown, however late: the benchmark measures the pipeline, not the receiver's age limit
    return dataclasses.replace(cfg, receiver_host="127.0.0.1", bind_host="127.0.0.1", display="none",
                               max_frame_age_ms=0, streams=streams)


def run(cfg: VideoConfig, seconds: float, codec: str | None = None, progress: bool = True) -> dict:
    bench_cfg = loopback_config(cfg, codec)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "video.toml"
        path.write_text(video_config_toml(bench_cfg))
        receiver = VideoReceiver(path, warmup_s=WARMUP_S)
        sender = VideoSender(path)
        unhealthy: list[str] = []
        try:
            receiver.start()
            sender.start()
            t0 = time.monotonic()
            with ProgressBar("bench video", period_s=0.1) as bar:
                total = round(seconds * 10)
                done = 0
                while done < total:
                    time.sleep(max(0.0, t0 + (done + 1) * 0.1 - time.monotonic()))
                    done += 1
                    if progress:
                        bar.update(done, total)
                    for child in (sender, receiver):
                        h = child.health()
                        if not h.ok:
                            unhealthy.append(f"{child.role}: {h.reason}")
                    if unhealthy:
                        break
        finally:
            sender_code = sender.stop()
            time.sleep(DRAIN_S)
            receiver_code = receiver.stop()
        sent, shown = sender.report(), receiver.report()
    streams = {}
    for s in bench_cfg.streams:
        r = shown.get(s.name, {})
        frames_sent = sent.get(s.name, {}).get("frames", 0)
        frames = r.get("frames", 0)
        streams[s.name] = {
            "codec": s.codec, "width": s.width, "height": s.height, "fps_configured": s.fps,
            "latency_ms_p50": r.get("latency_ms_p50"), "latency_ms_p99": r.get("latency_ms_p99"),
            "latency_ms_max": r.get("latency_ms_max"),
            "frames_lost": max(0, frames_sent - frames),  # sent but never shown, whatever the reason
            "frames_skipped": r.get("frames_lost", 0),  # of those, the ones between frames shown
            "fps": r.get("fps", 0.0), "frames": frames, "frames_sent": frames_sent,
            "packets_lost": r.get("packets_lost", 0),
        }
    within = (not unhealthy and all(v["latency_ms_p99"] is not None and v["latency_ms_p99"] <= BUDGET_LATENCY_MS_P99
                                    for v in streams.values()))
    return {"seconds": seconds, "warmup_s": WARMUP_S, "streams": streams,
            "budget_latency_ms_p99": BUDGET_LATENCY_MS_P99, "within_budget": within,
            "exit_codes": {"sender": sender_code, "receiver": receiver_code}, "problems": unhealthy}
