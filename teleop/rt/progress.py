"""A one-line progress bar for long runs on a terminal: elapsed time, speed against real time, ETA.

It draws only when its stream is a TTY (a pipe or a log file gets nothing) and uses no thread: the caller
calls update(done, total) from its loop, and the bar redraws at most every `min_interval_s` of the
monotonic clock it reads itself. For the CLI process, not for a controller.
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable
from typing import Self, TextIO


def _clock_text(seconds: float) -> str:
    s = int(seconds + 0.5)
    h, rest = divmod(s, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


class ProgressBar:
    """`label [#####-----]  42% 25.2/60.0 s, elapsed 0:05, 7.3x real time, ETA 0:08`.

    `period_s` is the simulated time of one unit of `done` (one cycle): with it the bar shows simulated
    seconds and the speed as a multiple of real time, without it units and units per second.
    """

    def __init__(self, label: str = "", *, period_s: float | None = None, stream: TextIO | None = None,
                 min_interval_s: float = 0.1, clock: Callable[[], float] = time.monotonic):
        self.label = label
        self.period_s = period_s
        self.stream = sys.stderr if stream is None else stream
        self.min_interval_s = min_interval_s
        self._clock = clock
        try:
            self.enabled = bool(self.stream.isatty())
        except (AttributeError, ValueError):  # no isatty, or a closed stream
            self.enabled = False
        self._start = clock()
        self._last_draw: float | None = None
        self._drawn_width = 0

    def update(self, done: int, total: int) -> None:
        """Report progress; redraws only if the interval has passed or the run is complete."""
        if not self.enabled:
            return
        now = self._clock()
        if (self._last_draw is not None and now - self._last_draw < self.min_interval_s
                and done < total):
            return
        self._last_draw = now
        self._draw(self.line(done, total, now - self._start))

    def line(self, done: int, total: int, elapsed_s: float) -> str:
        """The text of the bar for `done` of `total` after `elapsed_s` of wall time (fits the terminal)."""
        fraction = min(max(done / total, 0.0), 1.0) if total > 0 else 1.0
        if self.period_s is not None:
            amount = f"{done * self.period_s:.1f}/{total * self.period_s:.1f} s"
            rate = f"{done * self.period_s / elapsed_s:.1f}x real time" if elapsed_s > 0 else "-x real time"
        else:
            amount = f"{done}/{total}"
            rate = f"{done / elapsed_s:.0f}/s" if elapsed_s > 0 else "-/s"
        eta = _clock_text(elapsed_s * (total - done) / done) if 0 < done <= total else "-:--"
        tail = f" {100 * fraction:3.0f}% {amount}, elapsed {_clock_text(elapsed_s)}, {rate}, ETA {eta}"
        columns = shutil.get_terminal_size((80, 24)).columns
        head = f"{self.label} " if self.label else ""
        width = columns - 1 - len(head) - len(tail) - 2  # the bar takes what the text leaves, if >= 10 cells
        filled = round(fraction * width)
        bar = f"[{'#' * filled}{'-' * (width - filled)}]" if width >= 10 else ""
        return (head + bar + tail)[: columns - 1]

    def _draw(self, text: str) -> None:
        pad = " " * max(self._drawn_width - len(text), 0)  # wipe what a longer previous line left
        self.stream.write("\r" + text + pad)
        self.stream.flush()
        self._drawn_width = len(text)

    def close(self) -> None:
        """End the bar's line so that what follows starts on a fresh one. Safe to call twice."""
        if self.enabled and self._drawn_width:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn_width = 0

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
