"""`teleop demo --live HOST:PORT`: both nodes serve their channels live to a Foxglove WebSocket client while the
demo runs (the master's on PORT, the slave's on PORT + 1), and a bad address is refused before anything starts."""

from __future__ import annotations

import contextlib
import json
import re
import socket
import struct
import subprocess
import sys
import time

import pytest
from websockets.exceptions import ConnectionClosed

from teleop.errors import ConfigError
from teleop.rt.demo_live import live_addresses, live_urls
from tests.hil_rigs import ROOT


def test_port_zero_takes_two_free_ports_and_a_port_takes_it_and_the_next():
    free = live_addresses("127.0.0.1:0")
    assert set(free) == {"master", "slave"} and free["master"][1] != free["slave"][1] > 0
    for _ in range(20):  # a port whose next one is free too (the other may be taken meanwhile: try another)
        port = live_addresses("127.0.0.1:0")["master"][1]
        try:
            got = live_addresses(f"127.0.0.1:{port}")
        except ConfigError:
            continue
        assert got == {"master": ("127.0.0.1", port), "slave": ("127.0.0.1", port + 1)}
        break
    else:
        pytest.fail("no free pair of ports in 20 tries")
    assert live_urls({"master": ("h", 1), "slave": ("h", 2)}) == {"master": "ws://h:1", "slave": "ws://h:2"}
    assert live_urls(None) is None


@pytest.mark.parametrize("text, message", [
    ("localhost", "HOST:PORT wanted"),
    ("127.0.0.1:65535", "PORT \\+ 1"),
    ("127.0.0.1:99999", "HOST:PORT wanted"),
])
def test_a_bad_live_address_is_refused_naming_the_option(text, message):
    with pytest.raises(ConfigError, match=message):
        live_addresses(text)


def test_a_port_in_use_is_refused_naming_the_side():
    for _ in range(20):  # a listening port whose port below is free (the master's): try another if it is not
        with socket.socket() as busy:
            busy.bind(("127.0.0.1", 0))
            busy.listen()
            port = busy.getsockname()[1]
            try:
                live_addresses(f"127.0.0.1:{port - 1}")
            except ConfigError as exc:
                if "(slave)" not in str(exc):
                    continue
                assert f"port {port} (slave): Address already in use" in str(exc)
                return
            pytest.fail("a port another socket listens on was taken for the slave's view")
    pytest.fail("no free port below a listening one in 20 tries")


def test_an_ipv6_host_is_served_and_named_in_brackets():
    try:
        free = live_addresses("[::1]:0")
    except ConfigError as exc:  # a machine without IPv6 loopback
        pytest.skip(f"no IPv6 loopback here: {exc}")
    assert {host for host, _ in free.values()} == {"::1"}
    assert all(url.startswith("ws://[::1]:") for url in live_urls(free).values())
    assert live_addresses("::1:0")["master"][0] == "::1"


def _subscribed(stack: contextlib.ExitStack, url: str, topic: str, deadline: float):
    """A Foxglove WebSocket client at `url` (retried until the server is up, closed with `stack`), subscribed to
    `topic` (id 7)."""
    from websockets.sync.client import connect

    while True:
        try:
            ws = stack.enter_context(connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                                             open_timeout=20))
            break
        except ConnectionRefusedError:  # the node's start-up comes first; its server is up with its recorder
            assert time.monotonic() < deadline, f"no live view at {url}"
            time.sleep(0.2)
    advertised = {}
    while topic not in advertised:
        msg = json.loads(ws.recv(timeout=max(0.1, deadline - time.monotonic())))
        if msg["op"] == "advertise":
            advertised |= {c["topic"]: c for c in msg["channels"]}
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": advertised[topic]["id"]}]}))
    return ws


@pytest.mark.slow
def test_the_demo_serves_both_nodes_live_while_it_runs(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "teleop.rt.cli", "demo", "free-space", "--duration", "8",
                             "--out", str(tmp_path / "run"), "--live", "127.0.0.1:0", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        for line in proc.stderr:  # the addresses, printed before anything starts (a warning may come first)
            if "live view" in line:
                break
        urls = dict(re.findall(r"(master|slave) (ws://127\.0\.0\.1:\d+)", line))
        assert set(urls) == {"master", "slave"}, line
        deadline = time.monotonic() + 120
        with contextlib.ExitStack() as stack:  # both connected before the loops run: frames of both, at once
            clients = {side: _subscribed(stack, urls[side], f"/{side}/joint_state", deadline) for side in urls}
            frames = dict.fromkeys(urls, 0)
            closed = set()  # a node's server closes when its recorder stops (the demo ended)
            while (min(frames.values()) < 20 and time.monotonic() < deadline and proc.poll() is None
                   and len(closed) < len(clients)):
                for side, ws in clients.items():
                    if side in closed:
                        continue
                    try:
                        frame = ws.recv(timeout=0.05)
                    except TimeoutError:
                        continue
                    except ConnectionClosed:
                        closed.add(side)
                        continue
                    if isinstance(frame, bytes) and frame[0] == 1 and struct.unpack_from("<I", frame, 1)[0] == 7:
                        frames[side] += 1
        out, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    report = json.loads(out)
    if min(frames.values()) < 20:  # the demo ended first: only a node fault it reports may have ended it
        faults = [f for f in report["failures"] if "FAULT" in f]
        assert faults and proc.returncode == 1, (frames, report["failures"])
        pytest.skip(f"a node faulted before each had served 20 frames on this machine ({frames}): {faults[0]}")
    assert report["live"] == urls
    assert report["recording"]["records"] == report["recording"]["cycles"] > 0, err[-2000:]
