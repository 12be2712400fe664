"""`teleop demo --live HOST:PORT`: each node's recorder serves its channels live to the Foxglove app, the master's
on PORT and the slave's on PORT + 1 (two WebSocket servers: the nodes are two processes, as on two lab PCs; their
topics, /master/... and /slave/..., never clash). PORT 0 takes two free ports. The addresses are checked (the
host resolves and can be bound, the ports are free) before any process starts, so a bad one is one error at once."""

from __future__ import annotations

import socket

from teleop.errors import ConfigError

SIDES = ("master", "slave")


def live_addresses(text: str) -> dict[str, tuple[str, int]]:
    """{side: (host, port)} of the two live views for --live `text` (an IPv6 host bare or in brackets); ConfigError
    naming --live otherwise."""
    from teleop.rt.recorder import parse_live

    try:
        host, port = parse_live(text)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if port == 65535:
        raise ConfigError(f"--live {text!r}: the slave's view takes PORT + 1; allowed a PORT of 0 (any free ones) "
                          "to 65534")
    try:
        family, _, _, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                                      flags=socket.AI_PASSIVE)[0]
    except socket.gaierror as exc:
        raise ConfigError(f"--live {text!r}: host {host!r} does not resolve ({exc.strerror})") from None
    socks = []
    try:
        for i, side in enumerate(SIDES):
            s = socket.socket(family, socket.SOCK_STREAM)
            socks.append(s)
            # as the live server binds: a port a finished run left in TIME_WAIT is free to it
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            want = 0 if port == 0 else port + i
            try:
                s.bind((address[0], want, *address[2:]))
            except OSError as exc:
                what = f"port {want} ({side})" if port else "a free port"
                raise ConfigError(f"--live {text!r}: cannot serve on {host}, {what}: {exc.strerror or exc}") from None
        return {side: (host, s.getsockname()[1]) for side, s in zip(SIDES, socks)}
    finally:
        for s in socks:
            s.close()


def live_urls(addresses: dict[str, tuple[str, int]] | None) -> dict[str, str] | None:
    """{side: ws://host:port} for the report, or None without a live view."""
    from teleop.rt.recorder import live_url

    if addresses is None:
        return None
    return {side: live_url(host, port) for side, (host, port) in addresses.items()}
