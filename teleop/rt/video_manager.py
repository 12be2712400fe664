"""The video processes as children of a node (or of a benchmark or test): VideoSender on the slave, VideoReceiver
on the master. Each runs `teleop video send|receive --config FILE --events` and reads its JSON event lines
without blocking, so the 1 kHz process that owns it only polls (no thread, no blocking read, no GStreamer in
its own address space).

start() returns once the child is playing, or raises HardwareError with the child's own error text (a missing
GStreamer element names its Debian package); health() says whether it is alive, reporting on time and, for the
sender, sending frames; stop() sends SIGTERM (SIGKILL after `stop_timeout_s`) and returns the exit status, with
the last report and GStreamer's error text kept.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from teleop.errors import HardwareError
from teleop.rt.child_process import supervised

STDERR_KEEP_BYTES = 16384  # the tail of the child's stderr kept for error texts (GStreamer warnings included)


@dataclass(frozen=True)
class VideoHealth:
    ok: bool
    reason: str  # "ok", or why not: exited with N, no status for S s, not sending frames


class VideoChild:
    """One `teleop video ROLE` child process. Not started by the constructor: call start()."""

    def __init__(self, role: str, config: Path | str, extra: tuple[str, ...] = (), *, status_interval_s: float = 0.5,
                 env: dict | None = None, ready_timeout_s: float = 20.0, stop_timeout_s: float = 10.0):
        self.role, self.config = role, Path(config)
        verb = {"sender": "send", "receiver": "receive"}[role]
        self.argv = [sys.executable, "-m", "teleop.rt.cli", "video", verb, "--config", str(config), "--events",
                     "--status-interval", f"{status_interval_s:g}", *extra]
        self.status_interval_s = status_interval_s
        self.env, self.ready_timeout_s, self.stop_timeout_s = env, ready_timeout_s, stop_timeout_s
        self.proc: subprocess.Popen | None = None
        self.last_status: dict | None = None
        self.last_status_at: float | None = None
        self.stopped_event: dict | None = None
        self.returncode: int | None = None
        self._out = b""
        self._err = b""

    # --- reading the child without blocking ------------------------------------------------------------------

    def _read_available(self) -> list[dict]:
        for stream in (self.proc.stdout, self.proc.stderr):
            while True:
                try:
                    chunk = os.read(stream.fileno(), 65536)
                except BlockingIOError:
                    break
                if not chunk:
                    break
                if stream is self.proc.stderr:
                    self._err = (self._err + chunk)[-STDERR_KEEP_BYTES:]
                    continue
                self._out += chunk
        return self._parse_lines()

    def _parse_lines(self, final: bool = False) -> list[dict]:
        """The events of the complete lines read so far (`final`: the rest too, the child having exited)."""
        events = []
        *lines, self._out = self._out.split(b"\n")
        if final:
            lines, self._out = [*lines, self._out], b""
        for line in lines:
            if not line.strip():
                continue
            try:
                event = json.loads(line)
            except ValueError:  # not an event line: kept as text of what the child said
                self._err = (self._err + line + b"\n")[-STDERR_KEEP_BYTES:]
                continue
            events.append(event)
            if event.get("event") == "status":
                self.last_status, self.last_status_at = event, time.monotonic()
            elif event.get("event") == "stopped":
                self.stopped_event = event
        return events

    @property
    def stderr_text(self) -> str:
        return self._err.decode(errors="replace").strip()

    def error_text(self) -> str:
        """GStreamer's error from the child's stopped event, else the last line of its stderr."""
        if self.stopped_event is not None and self.stopped_event.get("error"):
            return self.stopped_event["error"]
        lines = [line for line in self.stderr_text.splitlines() if line.strip()]
        return lines[-1] if lines else ""

    # --- lifecycle ----------------------------------------------------------------------------------------------

    def start(self) -> dict:
        """Start the child and wait until it plays; its `ready` event. HardwareError with the child's error text if
        it exits or does not get ready within ready_timeout_s."""
        if self.proc is not None:
            raise HardwareError(f"video {self.role}: already started (pid {self.proc.pid})")
        self.proc = subprocess.Popen(self.argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     **supervised(self.env))
        for stream in (self.proc.stdout, self.proc.stderr):
            os.set_blocking(stream.fileno(), False)
        deadline = time.monotonic() + self.ready_timeout_s
        while time.monotonic() < deadline:
            for event in self._read_available():
                if event.get("event") == "ready":
                    self.last_status_at = time.monotonic()
                    return event
            if self.proc.poll() is not None:
                self._read_available()
                code = self.stop()
                raise HardwareError(f"video {self.role} ({' '.join(self.argv[3:])}) exited with {code} before it "
                                    f"played: {self.error_text() or 'no error text'}")
            select.select([self.proc.stdout, self.proc.stderr], [], [], 0.1)
        self.stop()
        raise HardwareError(f"video {self.role}: not playing after {self.ready_timeout_s:g} s"
                            + (f": {self.error_text()}" if self.error_text() else ""))

    def poll(self) -> list[dict]:
        """The events that arrived since the last call (never blocks)."""
        if self.proc is None:
            return []
        return self._read_available()

    def health(self) -> VideoHealth:
        """Alive, reporting within three status intervals, and healthy by its own account."""
        if self.proc is None:
            return VideoHealth(False, "not started")
        self.poll()
        code = self.proc.poll()
        if code is not None:
            return VideoHealth(False, f"exited with {code}" + (f": {self.error_text()}" if self.error_text() else ""))
        silent_s = time.monotonic() - (self.last_status_at or 0.0)
        if silent_s > 3 * self.status_interval_s + 1.0:
            return VideoHealth(False, f"no status for {silent_s:.1f} s")
        if self.last_status is not None and not self.last_status.get("healthy", True):
            return VideoHealth(False, "not sending frames on every stream" if self.role == "sender"
                               else "reports itself unhealthy")
        return VideoHealth(True, "ok")

    def stop(self) -> int:
        """SIGTERM, then SIGKILL after stop_timeout_s; the exit status (negative: killed by that signal).
        Safe to call twice."""
        if self.proc is None:
            return 0
        if self.returncode is not None:
            return self.returncode
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + self.stop_timeout_s
        while self.proc.poll() is None and time.monotonic() < deadline:
            self._read_available()
            select.select([self.proc.stdout, self.proc.stderr], [], [], 0.05)
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        for stream in (self.proc.stdout, self.proc.stderr):
            os.set_blocking(stream.fileno(), True)
        rest_out, rest_err = self.proc.communicate()
        self._out += rest_out or b""
        self._err = (self._err + (rest_err or b""))[-STDERR_KEEP_BYTES:]
        self._parse_lines(final=True)
        self.returncode = self.proc.returncode
        return self.returncode

    def report(self) -> dict:
        """Per stream counts (and latency, for the receiver): from the stopped event, else the last status."""
        source = self.stopped_event or self.last_status or {}
        return source.get("streams", {})

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()


class VideoSender(VideoChild):
    """The slave's cameras to the receiver (`host` overrides the config's receiver_host)."""

    def __init__(self, config: Path | str, host: str | None = None, **kwargs):
        super().__init__("sender", config, ("--host", host) if host else (), **kwargs)


class VideoReceiver(VideoChild):
    """The streams to the display (`display` overrides the config's), with latency and lost frames."""

    def __init__(self, config: Path | str, display: str | None = None, warmup_s: float = 0.0,
                 frames_out: Path | str | None = None, **kwargs):
        """frames_out: the CSV of every frame shown, written by the child at its stop (VideoProcess.write_frames)."""
        extra = (("--display", display) if display else ()) + (("--warmup", f"{warmup_s:g}") if warmup_s else ())
        extra += ("--frames-out", str(frames_out)) if frames_out is not None else ()
        super().__init__("receiver", config, extra, **kwargs)
