"""The terminal progress bar: silent off a TTY, rate-limited redraws, honest rate and ETA."""

import io

from teleop.rt.progress import ProgressBar


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_silent_when_the_stream_is_not_a_terminal():
    stream = io.StringIO()
    bar = ProgressBar("run", stream=stream)
    for k in range(100):
        bar.update(k, 100)
    bar.close()
    assert stream.getvalue() == ""


def test_redraws_at_most_every_interval_and_always_at_the_end():
    stream, clock = FakeTTY(), Clock()
    bar = ProgressBar("run", stream=stream, clock=clock, min_interval_s=0.1)
    for k in range(1, 1001):
        clock.t = k * 0.001  # 1000 updates over one second
        bar.update(k, 1000)
    draws = stream.getvalue().count("\r")
    assert 9 <= draws <= 12
    assert "100%" in stream.getvalue().split("\r")[-1]


def test_rate_is_simulated_over_wall_time_and_eta_follows():
    bar = ProgressBar("sim", period_s=0.001, stream=FakeTTY())
    text = bar.line(5000, 20000, elapsed_s=1.0)  # 5 s simulated in 1 s of wall time
    assert "5.0x real time" in text and "5.0/20.0 s" in text and "ETA 0:03" in text and " 25%" in text
