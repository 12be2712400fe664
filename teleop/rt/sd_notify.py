"""systemd's notify protocol (sd_notify(3)), without a library: one datagram per message to the AF_UNIX socket
named by NOTIFY_SOCKET (a leading '@' is the abstract namespace), fields `KEY=value` separated by newlines.

A node sends READY=1 once its hardware is active, WATCHDOG=1 from its loop at half the interval systemd asks
for (WATCHDOG_USEC, for this process when WATCHDOG_PID is unset or ours), STATUS=... lines, and STOPPING=1.
Sending never blocks and never raises: the socket is non-blocking, and a message the manager could not take
(socket gone, queue full) is counted in `dropped`. Outside systemd (no NOTIFY_SOCKET) every send is a no-op.
"""

from __future__ import annotations

import os
import socket

from teleop.errors import ConfigError

NS_PER_US = 1000


def socket_address(value: str) -> str | bytes:
    """NOTIFY_SOCKET's value as a socket address: a path, or '@name' -> b'\\0name' (abstract namespace)."""
    if value.startswith("@"):
        return b"\0" + value[1:].encode()
    if value.startswith("/"):
        return value
    raise ConfigError(f"NOTIFY_SOCKET = {value!r}: allowed an absolute path or '@name' (abstract namespace); "
                      "vsock addresses are not supported")


def watchdog_interval_ns(environ=os.environ, pid: int | None = None) -> int | None:
    """The watchdog timeout systemd set for this process, in ns (None: no watchdog, or it is another process's)."""
    usec = environ.get("WATCHDOG_USEC")
    if not usec:
        return None
    watchdog_pid = environ.get("WATCHDOG_PID")
    if watchdog_pid and watchdog_pid.strip() != str(os.getpid() if pid is None else pid):
        return None
    try:
        value = int(usec)
    except ValueError:
        value = 0
    if value <= 0:
        raise ConfigError(f"WATCHDOG_USEC = {usec!r}: allowed a whole number of microseconds > 0")
    return value * NS_PER_US


class Notifier:
    """The connection to the service manager, opened once. `send` is real-time safe (one non-blocking sendto)."""

    def __init__(self, environ=os.environ):
        value = environ.get("NOTIFY_SOCKET")
        self.address = socket_address(value) if value else None
        self.sent = 0
        self.dropped = 0
        self._sock = None
        if self.address is not None:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC | socket.SOCK_NONBLOCK)
        self.watchdog_ns = watchdog_interval_ns(environ)
        self._next_ping_ns: int | None = None
        # keep the encoded message: the loop sends it without building a new bytes object
        self._watchdog_msg = b"WATCHDOG=1"

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def send(self, message: str | bytes) -> bool:
        """Send one datagram ('READY=1', 'STATUS=...', or several fields joined by newlines)."""
        if self._sock is None:
            return False
        data = message if isinstance(message, bytes) else message.encode()
        try:
            self._sock.sendto(data, self.address)
        except OSError:  # no manager listening, queue full (EAGAIN): count it, never block the loop
            self.dropped += 1
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        return self.send("READY=1" if status is None else f"READY=1\nSTATUS={status}")

    def status(self, text: str) -> bool:
        if "\n" in text:
            raise ValueError(f"STATUS text {text!r}: one line, no newline")
        return self.send(f"STATUS={text}")

    def stopping(self, status: str | None = None) -> bool:
        return self.send("STOPPING=1" if status is None else f"STOPPING=1\nSTATUS={status}")

    def watchdog(self) -> bool:
        return self.send(self._watchdog_msg)

    def watchdog_due(self, t_ns: int) -> bool:
        """From the loop, each cycle with the cycle's time: sends WATCHDOG=1 at half the watchdog interval (the
        margin sd_watchdog_enabled(3) recommends). Returns whether it sent."""
        if self.watchdog_ns is None or self._sock is None:
            return False
        if self._next_ping_ns is not None and t_ns < self._next_ping_ns:
            return False
        self._next_ping_ns = t_ns + self.watchdog_ns // 2
        return self.watchdog()

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
