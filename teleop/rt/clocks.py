"""The clocks a fixed-rate loop runs on: CLOCK_MONOTONIC with absolute sleeps, and a virtual clock for tests.

A clock has two methods, `now_ns() -> int` and `sleep_until(deadline_ns)`. Python has no absolute sleep
(`time.clock_nanosleep` does not exist), so the monotonic clock calls libc's clock_nanosleep with TIMER_ABSTIME
through ctypes: the deadline is exact whatever happens between reading the clock and going to sleep, and a
signal (EINTR) sleeps again to the same deadline. Two other waits are kept to compare against it in
`teleop bench loop --wait`: a relative `time.sleep` (which CPython turns into an absolute sleep from its own
reading of the clock), and an absolute sleep to `spin_ns` before the deadline followed by a busy-wait.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import time

from teleop.errors import ConfigError

TIMER_ABSTIME = 1
WAITS = ("abstime", "relative", "spin")
NS_PER_S = 1_000_000_000


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _libc_clock_nanosleep():
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    fn = libc.clock_nanosleep
    fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.POINTER(_Timespec)]
    fn.restype = ctypes.c_int  # returns the error number itself (not -1 and errno)
    return fn


class MonotonicClock:
    """CLOCK_MONOTONIC in integer nanoseconds; `sleep_until` never returns before the deadline."""

    def __init__(self, wait: str = "abstime", spin_ns: int = 0):
        if wait not in WAITS:
            raise ConfigError(f"wait = {wait!r}: allowed one of {', '.join(WAITS)}")
        if isinstance(spin_ns, bool) or not isinstance(spin_ns, int) or not 0 <= spin_ns <= 1_000_000:
            raise ConfigError(f"spin_ns = {spin_ns!r}: allowed an integer 0 to 1000000 (1 ms)")
        if wait == "spin" and spin_ns == 0:
            raise ConfigError("spin_ns = 0: wait = 'spin' needs a spin margin > 0")
        self.wait, self.spin_ns = wait, spin_ns
        self._clock_id = time.CLOCK_MONOTONIC
        self._nanosleep = _libc_clock_nanosleep()
        self._ts = _Timespec()  # reused: no allocation per sleep
        self._ts_ref = ctypes.byref(self._ts)
        self.sleep_until = {"abstime": self._sleep_abstime, "relative": self._sleep_relative,
                            "spin": self._sleep_spin}[wait]

    def now_ns(self) -> int:
        return time.clock_gettime_ns(self._clock_id)

    def _sleep_abstime(self, deadline_ns: int) -> None:
        ts = self._ts
        ts.tv_sec, ts.tv_nsec = divmod(deadline_ns, NS_PER_S)
        while self._nanosleep(self._clock_id, TIMER_ABSTIME, self._ts_ref, None) == errno.EINTR:
            pass  # a signal: its Python handler runs after we return; sleep again to the same deadline

    def _sleep_relative(self, deadline_ns: int) -> None:
        remaining_ns = deadline_ns - time.clock_gettime_ns(self._clock_id)
        if remaining_ns > 0:
            time.sleep(remaining_ns / NS_PER_S)

    def _sleep_spin(self, deadline_ns: int) -> None:
        self._sleep_abstime(deadline_ns - self.spin_ns)
        clock, cid = time.clock_gettime_ns, self._clock_id
        while clock(cid) < deadline_ns:
            pass


class VirtualClock:
    """A clock that moves only when told: `sleep_until` jumps to the deadline (plus `wake_latency_ns`, a fixed
    number or a function of the deadline), `advance(ns)` stands for work done. Repeatable to the nanosecond."""

    def __init__(self, start_ns: int = 0, wake_latency_ns=0):
        self.t_ns = start_ns
        self._latency = wake_latency_ns if callable(wake_latency_ns) else (lambda _deadline: wake_latency_ns)
        self.sleeps = 0

    def now_ns(self) -> int:
        return self.t_ns

    def sleep_until(self, deadline_ns: int) -> None:
        self.sleeps += 1
        if deadline_ns > self.t_ns:
            self.t_ns = deadline_ns
        self.t_ns += self._latency(deadline_ns)

    def advance(self, ns: int) -> None:
        if ns < 0:
            raise ValueError(f"advance ns = {ns}: a clock does not go back")
        self.t_ns += ns
