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


class SimHwChild:
    """A running `teleop sim-hw SIDE --config FILE --json [extra...]`; close() stops it (idempotent)."""

    def __init__(self, side: str, config: Path | str, extra=(), timeout_s: float = 30.0, cwd=None, env=None,
                 stopping=lambda: False):
        """stopping(): true once the caller was asked to stop (a signal): the wait for the ready line ends."""
        cmd = [sys.executable, "-m", "teleop.rt.cli", "sim-hw", side, "--config", str(config), "--json", *extra]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd,
                                     **supervised(env))
        deadline = time.monotonic() + timeout_s
        line = ""
        while time.monotonic() < deadline and self.proc.poll() is None and not stopping():
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.2)
            if ready:
                line = self.proc.stdout.readline()
                break
        self.stderr_text = ""
        if not line:
            err = ""
            if self.proc.poll() is not None and self.proc.stderr is not None:
                err = self.proc.stderr.read().strip()
            self.close()
            raise HardwareError(f"teleop sim-hw {side} --config {config} did not get ready in {timeout_s:g} s"
                                + (f": {err}" if err else ""))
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
