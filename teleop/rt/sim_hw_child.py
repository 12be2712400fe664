"""`teleop sim-hw` as a child process: started, waited for until its ready line, stopped with SIGTERM."""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

from teleop.errors import HardwareError
from teleop.rt.child_process import supervised


class SimHwNotReady(HardwareError):
    """A simulator that did not print its ready line (it ended, the wait timed out, or the caller was stopping);
    the process is stopped, and what it was is kept for the caller's report."""

    def __init__(self, message: str, argv: list[str], pid: int, exit_code: int | None, stderr_text: str):
        super().__init__(message)
        self.argv, self.pid, self.exit_code, self.stderr_text = argv, pid, exit_code, stderr_text


class SimHwChild:
    """A running `teleop sim-hw SIDE --config FILE --json [extra...]`; close() stops it (idempotent)."""

    def __init__(self, side: str, config: Path | str, extra=(), timeout_s: float = 30.0, cwd=None, env=None,
                 stopping=lambda: False):
        """stopping(): true once the caller was asked to stop (a signal): the wait for the ready line ends."""
        cmd = [sys.executable, "-m", "teleop.rt.cli", "sim-hw", side, "--config", str(config), "--json", *extra]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd,
                                     **supervised(env))
        deadline = time.monotonic() + timeout_s
        line, ready = "", []
        while time.monotonic() < deadline and self.proc.poll() is None and not stopping():
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.2)
            if ready:
                line = self.proc.stdout.readline()
                break
        self.stderr_text = ""
        if not line:
            err = ""
            stopped = stopping()
            if ready and not stopped:  # its stdout closed: it is ending, its exit code follows
                try:
                    self.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    pass
            ended = self.proc.poll() is not None
            if ended and self.proc.stderr is not None:
                err = self.proc.stderr.read().strip()
            code = self.close()
            err = err or self.stderr_text.strip()
            what = ("was stopped before it got ready" if stopped and not ended else
                    f"exited with code {code} before it got ready" if ended else
                    "closed its output before its ready line" if ready else
                    f"did not get ready in {timeout_s:g} s")
            last = err.splitlines()[-1] if err else ""  # its error line (the whole stderr is kept)
            raise SimHwNotReady(f"teleop sim-hw {side} --config {config} {what}" + (f": {last}" if last else ""),
                                list(self.proc.args), self.proc.pid, code, err)
        self.ready = json.loads(line)
        self.stderr_text = ""

    def close(self) -> int | None:
        """Stop the process (SIGTERM, then SIGKILL after 10 s); its stderr is kept in `stderr_text`."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            _, err = self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        except ValueError:  # already closed
            err = ""
        if err:
            self.stderr_text = err
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
