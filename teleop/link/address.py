"""HOST:PORT strings of the link's configuration and command lines, resolved once to (ip, port)."""

from __future__ import annotations

import socket

from teleop.errors import ConfigError


def parse_address(text: str, what: str, allow_port_zero: bool = False) -> tuple[str, int]:
    """(ip, port) of 'HOST:PORT' (IPv4; HOST a name or dotted quad). Raises ConfigError naming `what`."""
    host, sep, port_text = str(text).rpartition(":")
    if not sep or not host:
        raise ConfigError(f"{what} = {text!r}: expected HOST:PORT, e.g. 127.0.0.1:47110")
    try:
        port = int(port_text)
    except ValueError:
        raise ConfigError(f"{what} = {text!r}: port {port_text!r} is not an integer; allowed 1-65535") from None
    low = 0 if allow_port_zero else 1
    if not low <= port <= 65535:
        raise ConfigError(f"{what} = {text!r}: port {port}: allowed {low}-65535"
                          + (" (0: any free port)" if allow_port_zero else ""))
    try:
        ip = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][0]
    except socket.gaierror as exc:
        raise ConfigError(f"{what} = {text!r}: cannot resolve host {host!r} ({exc.strerror})") from None
    return ip, port


def bound_udp_socket(local: tuple[str, int]) -> socket.socket:
    """A non-blocking UDP socket bound at `local` (port 0: any free port); closed again if binding fails."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setblocking(False)
        sock.bind(local)
    except OSError:
        sock.close()
        raise
    return sock
