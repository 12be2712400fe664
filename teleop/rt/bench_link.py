"""`teleop bench link`: the link's round trip against a raw UDP ping-pong of the same sizes, in one run.

Two processes on loopback: this one, and a forked echo process that answers both kinds. Every 1 ms cycle
makes one ping-pong of each kind, in alternating order: our endpoints (a command packet out, a feedback
packet back, the RTT from the echo fields: the echo side's time between arrival and reply taken out) and two
plain sockets sending datagrams of the same sizes (RTT = the time from sendto to recvfrom, the echo side
replying at once). Each has half the cycle for its reply; one arriving later is late, not lost. So both see
the machine at the same moments: on a shared machine a woken process runs cold, and its first system call
costs several times its hot cost, for both kinds alike. Budget (DESIGN.md section 11): ratio_p50 <= 1.3 and nothing lost.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import select
import socket
import time

import numpy as np

from teleop.link.auth import Tagger
from teleop.link.endpoint import LinkEndpoint
from teleop.link.packets import COMMAND_SIZE, FEEDBACK_SIZE, TYPE_COMMAND, TYPE_FEEDBACK
from teleop.link.session import LinkSession
from teleop.rt.link_roundtrip import LATE_GRACE_NS, serve_once

PERIOD_NS = 1_000_000
BUDGET_RATIO_P50 = 1.3
LOOPBACK = "127.0.0.1"
_P = np.zeros(3)
_Q = np.array((1.0, 0.0, 0.0, 0.0))


def _echo_process(pipe, tagger: Tagger) -> None:
    """The echo side: our endpoint answering commands, a raw socket answering datagrams, until told to stop."""
    with LinkEndpoint((LOOPBACK, 0), None, LinkSession(TYPE_FEEDBACK, TYPE_COMMAND, tagger)) as endpoint, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        raw.bind((LOOPBACK, 0))
        raw.setblocking(False)
        reply = bytearray(FEEDBACK_SIZE)
        pipe.send((endpoint.local, raw.getsockname()))
        fds = (endpoint.fileno(), raw.fileno(), pipe.fileno())
        while True:
            readable = select.select(fds, (), (), 1.0)[0]
            if endpoint.fileno() in readable:
                serve_once(endpoint)
            if raw.fileno() in readable:
                while True:
                    try:
                        data, source = raw.recvfrom(2048)
                    except BlockingIOError:
                        break
                    reply[:4] = data[:4]  # the ping's number, so a late reply is told from a lost one
                    raw.sendto(reply, source)
            if pipe.fileno() in readable:
                return


class _Pinger:
    """One kind of ping-pong (ours or raw): send one, wait for its reply until a deadline, keep the RTTs."""

    def __init__(self, n_cycles: int):
        self.rtt_ns = np.zeros(n_cycles, dtype=np.int64)
        self.n_rtt = 0
        self.answered: set[int] = set()


def _raw_ping(sock: socket.socket, peer, ping: bytearray, k: int, deadline: int, r: _Pinger) -> None:
    fd = sock.fileno()
    ping[:4] = k.to_bytes(4, "little")  # the echo side copies it back
    t_send = time.monotonic_ns()
    sock.sendto(ping, peer)
    while (now := time.monotonic_ns()) < deadline and k not in r.answered:
        if select.select((fd,), (), (), (deadline - now) * 1e-9)[0]:
            while True:  # a late reply of an earlier cycle may be queued before this one's
                try:
                    data, _ = sock.recvfrom(2048)
                except BlockingIOError:
                    break
                j = int.from_bytes(data[:4], "little")
                r.answered.add(j)
                if j == k:
                    r.rtt_ns[r.n_rtt] = time.monotonic_ns() - t_send
                    r.n_rtt += 1


def _link_ping(endpoint: LinkEndpoint, deadline: int, r: _Pinger) -> None:
    session, fd = endpoint.session, endpoint.fileno()
    session.pack_command(0, _P, _Q, _P, _P, None, False)
    endpoint.send_bytes(session.stamp(time.monotonic_ns()))
    seq = session.seq
    while (now := time.monotonic_ns()) < deadline and seq not in r.answered:
        if select.select((fd,), (), (), (deadline - now) * 1e-9)[0]:
            while True:
                packet = endpoint.poll(time.monotonic_ns(), end_cycle=False, max_datagrams=1)
                if packet is not None:
                    r.answered.add(packet.header.echo_seq)
                elif not select.select((fd,), (), (), 0)[0]:
                    break
    session.end_cycle()


def run(seconds: float, hmac: bool = False) -> dict:
    """The measurement; with hmac, both sides sign with HMAC-SHA256 (a random key for the run), else CRC-32."""
    n = int(round(seconds * 1e9 / PERIOD_NS))
    tagger = Tagger(os.urandom(32) if hmac else None)
    ctx = mp.get_context("fork")
    parent_end, child_end = ctx.Pipe()
    echo = ctx.Process(target=_echo_process, args=(child_end, tagger), daemon=True)
    echo.start()
    raw_r, link_r = _Pinger(n), _Pinger(n)
    try:
        link_address, raw_address = parent_end.recv()
        with LinkEndpoint((LOOPBACK, 0), link_address, LinkSession(TYPE_COMMAND, TYPE_FEEDBACK, tagger)) as endpoint, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.bind((LOOPBACK, 0))
            raw.setblocking(False)
            ping = bytearray(COMMAND_SIZE)
            first_seq = endpoint.session.seq + 1
            t0 = time.monotonic_ns()
            for k in range(n):
                start = time.monotonic_ns()
                # each gets half a period, even in a cycle that starts late (the process catching up)
                half = max(t0 + k * PERIOD_NS + PERIOD_NS // 2, start + PERIOD_NS // 2)
                end = max(t0 + (k + 1) * PERIOD_NS, half + PERIOD_NS // 2)
                if k % 2:  # the order alternates, so that neither is always the one right after the sleep
                    _raw_ping(raw, raw_address, ping, k, half, raw_r)
                    _link_ping(endpoint, end, link_r)
                else:
                    _link_ping(endpoint, half, link_r)
                    _raw_ping(raw, raw_address, ping, k, end, raw_r)
                if (now := time.monotonic_ns()) < end:
                    time.sleep((end - now) * 1e-9)
            grace = time.monotonic_ns() + LATE_GRACE_NS  # late replies are not lost (they have no RTT here)
            while time.monotonic_ns() < grace and (len(raw_r.answered) < n or len(link_r.answered) < n):
                _raw_ping_drain(raw, raw_r)
                packet = endpoint.poll(time.monotonic_ns(), end_cycle=False, max_datagrams=1)
                if packet is None:
                    time.sleep(0.001)
                else:
                    link_r.answered.add(packet.header.echo_seq)
            link_answered = sum(1 for s in link_r.answered if first_seq <= s < first_seq + n)
            link_rtt = endpoint.stats.rtt_us()
            rejected = sum(endpoint.stats.rejected.values())
    finally:
        parent_end.send("stop")
        echo.join(timeout=5)
        if echo.is_alive():
            echo.kill()
            echo.join()
    raw_rtt = raw_r.rtt_ns[:raw_r.n_rtt] * 1e-3
    raw_answered = sum(1 for j in raw_r.answered if 0 <= j < n)
    pct = lambda a, q: round(float(np.percentile(a, q)), 1) if a.size else None  # noqa: E731
    rtt_p50, raw_p50 = pct(link_rtt, 50), pct(raw_rtt, 50)
    ratio = round(rtt_p50 / raw_p50, 3) if rtt_p50 and raw_p50 else None
    lost_link, lost_raw = n - link_answered, n - raw_answered
    lost = lost_link + lost_raw
    return {"seconds": seconds, "cycles": n, "tag": "hmac-sha256" if hmac else "crc32", "packet_bytes": [COMMAND_SIZE, FEEDBACK_SIZE],
            "rtt_p50_us": rtt_p50, "rtt_p99_us": pct(link_rtt, 99), "rtt_max_us": pct(link_rtt, 100),
            "raw_udp_rtt_p50_us": raw_p50, "raw_udp_rtt_p99_us": pct(raw_rtt, 99),
            "raw_udp_rtt_max_us": pct(raw_rtt, 100), "ratio_p50": ratio, "lost": lost, "lost_link": lost_link,
            "lost_raw": lost_raw, "rejected": rejected, "budget_ratio_p50": BUDGET_RATIO_P50,
            "within_budget": ratio is not None and ratio <= BUDGET_RATIO_P50 and lost == 0}


def _raw_ping_drain(sock: socket.socket, r: _Pinger) -> None:
    while True:
        try:
            data, _ = sock.recvfrom(2048)
        except BlockingIOError:
            return
        r.answered.add(int.from_bytes(data[:4], "little"))
