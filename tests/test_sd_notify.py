"""The notify protocol on a test NOTIFY_SOCKET: a real AF_UNIX datagram socket, at a path and in the abstract
namespace, receives exactly the messages systemd expects; sending never blocks and never raises."""

import itertools
import os
import socket
import subprocess
import sys
import time

import pytest

from teleop.errors import ConfigError
from teleop.rt.sd_notify import Notifier, socket_address, watchdog_interval_ns

_names = itertools.count()


@pytest.fixture(params=["path", "abstract"])
def manager(request, tmp_path):
    """A stand-in for the service manager: (NOTIFY_SOCKET value, receive(), the socket)."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    if request.param == "path":
        value = str(tmp_path / "notify")
        sock.bind(value)
    else:
        value = f"@teleop-test-{os.getpid()}-{next(_names)}"
        sock.bind(b"\0" + value[1:].encode())
    sock.settimeout(5)

    def receive():
        return sock.recv(4096).decode()

    yield value, receive, sock
    sock.close()


def test_ready_status_watchdog_stopping_arrive_as_systemd_reads_them(manager):
    value, receive, _ = manager
    with Notifier({"NOTIFY_SOCKET": value}) as n:
        assert n.enabled
        assert n.ready(status="hardware active")
        assert n.status("ENGAGED, 0 overruns")
        assert n.watchdog()
        assert n.stopping()
        assert n.sent == 4 and n.dropped == 0
    assert receive() == "READY=1\nSTATUS=hardware active"
    assert receive() == "STATUS=ENGAGED, 0 overruns"
    assert receive() == "WATCHDOG=1"
    assert receive() == "STOPPING=1"


def test_watchdog_pings_at_half_the_interval_on_the_loop_times(manager):
    value, receive, sock = manager
    env = {"NOTIFY_SOCKET": value, "WATCHDOG_USEC": "20000", "WATCHDOG_PID": str(os.getpid())}
    with Notifier(env) as n:
        assert n.watchdog_ns == 20_000_000
        sent_at = [t for t in range(0, 50_000_000, 1_000_000) if n.watchdog_due(t)]  # 50 cycles of 1 ms
    assert sent_at == [0, 10_000_000, 20_000_000, 30_000_000, 40_000_000]
    assert [receive() for _ in sent_at] == ["WATCHDOG=1"] * 5


def test_a_full_queue_or_a_missing_manager_is_counted_and_never_blocks(manager, tmp_path):
    value, _, _ = manager  # nobody reads: the receive queue fills (max_dgram_qlen, 10 by default)
    with Notifier({"NOTIFY_SOCKET": value}) as n:
        t0 = time.monotonic()
        for _ in range(2000):
            n.watchdog()
        assert time.monotonic() - t0 < 5  # loose: a blocking send would hang here for ever
        assert n.dropped > 0 and n.sent + n.dropped == 2000
    with Notifier({"NOTIFY_SOCKET": str(tmp_path / "nobody-here")}) as n:
        assert n.ready() is False and n.dropped == 1


def test_outside_systemd_every_send_is_a_no_op():
    with Notifier({}) as n:
        assert not n.enabled and n.ready() is False and n.watchdog_due(0) is False
        assert n.sent == 0 and n.dropped == 0


def test_the_watchdog_of_another_process_is_not_ours():
    assert watchdog_interval_ns({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": "1"}, pid=4242) is None
    assert watchdog_interval_ns({"WATCHDOG_USEC": "500000"}, pid=4242) == 500_000_000
    assert watchdog_interval_ns({}) is None


@pytest.mark.parametrize("env, message", [
    ({"WATCHDOG_USEC": "2s"}, "WATCHDOG_USEC = '2s': allowed a whole number of microseconds > 0"),
    ({"WATCHDOG_USEC": "0"}, "WATCHDOG_USEC = '0': allowed"),
])
def test_a_bad_watchdog_interval_is_refused_naming_the_variable(env, message):
    with pytest.raises(ConfigError, match=message):
        watchdog_interval_ns(env)


def test_a_bad_notify_socket_is_refused_naming_the_variable():
    with pytest.raises(ConfigError, match="NOTIFY_SOCKET = 'vsock:2:1234': allowed an absolute path or '@name'"):
        socket_address("vsock:2:1234")
    assert socket_address("@x") == b"\0x" and socket_address("/run/n") == "/run/n"


_NODE = """
import os
from teleop.rt.clocks import MonotonicClock
from teleop.rt.fixed_rate_loop import FixedRateLoop
from teleop.rt.sd_notify import Notifier

n = Notifier()
n.ready(status="pid %d" % os.getpid())
loop = FixedRateLoop(lambda deadline_ns, wake_ns: n.watchdog_due(deadline_ns), 1_000_000, MonotonicClock())
stats = loop.run(60)
n.stopping()
print(n.sent, n.dropped, stats.missed_deadlines)
"""


def test_a_process_started_with_notify_socket_reports_ready_pings_and_stopping(manager):
    value, receive, _ = manager
    env = {**os.environ, "NOTIFY_SOCKET": value, "WATCHDOG_USEC": "40000"}
    proc = subprocess.run([sys.executable, "-c", _NODE], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    messages = []
    while not messages or messages[-1] != "STOPPING=1":
        messages.append(receive())
    assert messages[0].startswith("READY=1\nSTATUS=pid ")
    sent, dropped, missed = map(int, proc.stdout.split())
    assert dropped == 0 and sent == len(messages)
    # 60 cycles of 1 ms, a ping every 20 ms of the loop's deadlines: 3, more only if deadlines were skipped
    assert messages[1:-1] == ["WATCHDOG=1"] * (sent - 2)
    assert sent - 2 == 3 if missed == 0 else sent - 2 >= 3
