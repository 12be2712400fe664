"""The link session and endpoint: sequence rules, replay window, statistics, the echo's round trip, and the
endpoint over real sockets on loopback (drain, newest kept, only the peer heard)."""

import select
import socket

import numpy as np
import pytest

from link_helpers import KEY, make_pair, random_command, random_feedback
from teleop.link.endpoint import LinkEndpoint
from teleop.link.packets import TYPE_COMMAND, TYPE_FEEDBACK
from teleop.link.session import REPLAY_WINDOW, LinkSession
from teleop.link.stats import SUCCESS_WINDOW_CYCLES

LOOPBACK = ("127.0.0.1", 0)


def _commands(n, key=None, t0=0, step=1_000_000):
    master, slave = make_pair(key)
    rng = np.random.default_rng(0)
    return [random_command(master, rng, t0 + i * step)[0] for i in range(n)], slave


def test_newest_is_kept_older_are_reordered_repeats_are_duplicates_gaps_are_lost():
    packets, slave = _commands(12)
    order = [0, 1, 3, 2, 2, 5, 4, 9, 11]  # 6, 7, 8 and 10 never arrive (seqs 7, 8, 9, 11)
    accepted = [slave.receive(packets[i], 100 + k) is not None for k, i in enumerate(order)]
    assert accepted == [True, True, True, False, False, True, False, True, True]
    s = slave.stats
    assert (s.accepted, s.reordered, s.duplicate, s.lost) == (6, 2, 1, 4)
    assert (s.first_seq, s.newest_seq) == (1, 12)
    late = slave.receive(packets[10], 200)  # a lost one arriving late is reordered, no longer lost
    assert late is None and (s.reordered, s.lost) == (3, 3)


def test_a_replayed_packet_older_than_the_window_is_rejected():
    packets, slave = _commands(REPLAY_WINDOW + 10, key=KEY)
    for i, p in enumerate(packets):
        assert slave.receive(p, i) is not None
    assert slave.receive(packets[2], 10**9) is None and slave.stats.rejected["replay"] == 1
    assert slave.receive(packets[-5], 10**9) is None and slave.stats.duplicate == 1  # in the window: seen


def test_a_restarted_peer_is_followed_when_its_clock_is_later():
    first, slave = _commands(REPLAY_WINDOW + 5)
    for i, p in enumerate(first):
        slave.receive(p, i)
    master2 = LinkSession(TYPE_COMMAND, TYPE_FEEDBACK)  # the master process restarted: seq from 1 again
    rng = np.random.default_rng(9)
    later = random_command(master2, rng, t_ns=10**12)[0]
    assert slave.receive(later, 10**12 + 5) is not None
    assert slave.stats.restarts == 1 and slave.stats.newest_seq == 1 and slave.stats.lost == 0


def test_success_rate_is_over_the_last_hundred_cycles():
    packets, slave = _commands(300)
    it = iter(packets)
    for k in range(250):
        if k < 150 or k % 4 == 0:  # all, then one cycle in four
            slave.receive(next(it), k)
        slave.end_cycle()
    assert slave.stats.success_rate == pytest.approx(0.25)
    assert slave.stats.cycles == 250


@pytest.mark.parametrize("key", [None, KEY], ids=["crc32", "hmac"])
def test_rtt_from_the_echo_equals_the_round_trip_on_a_virtual_clock(key):
    """Over real sockets on loopback, times passed in: the master's RTT from each feedback's echo is the
    virtual time the round trip took without the slave's hold between arrival and reply."""
    master_s, slave_s = make_pair(key)
    with LinkEndpoint(LOOPBACK, None, master_s) as master, LinkEndpoint(LOOPBACK, None, slave_s) as slave:
        master.set_peer(slave.local)
        slave.set_peer(master.local)
        rng = np.random.default_rng(7)
        expected = []
        t = 0
        for _ in range(40):
            out_ms, hold, back = (int(x) for x in rng.integers(10_000, 900_000, size=3))
            t_sent = t
            master.send_bytes(random_command_bytes(master_s, rng, t_sent))
            _wait(slave)
            assert slave.poll(t_sent + out_ms) is not None
            slave.send_bytes(random_feedback_bytes(slave_s, rng, t_sent + out_ms + hold))
            _wait(master)
            assert master.poll(t_sent + out_ms + hold + back) is not None
            expected.append(out_ms + back)
            t += 2_000_000
        assert master.stats.rtt_ns().tolist() == expected


def random_command_bytes(session, rng, t_ns):
    return random_command(session, rng, t_ns)[0]


def random_feedback_bytes(session, rng, t_ns):
    return random_feedback(session, rng, t_ns)[0]


def _wait(endpoint, timeout_s=2.0):
    assert select.select((endpoint.fileno(),), (), (), timeout_s)[0], "no datagram on loopback within 2 s"


def test_endpoint_drains_keeps_the_newest_and_hears_only_its_peer():
    master_s, slave_s = make_pair(None)
    with LinkEndpoint(LOOPBACK, None, slave_s) as slave, LinkEndpoint(LOOPBACK, None, master_s) as master, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:
        slave.set_peer(master.local)
        master.set_peer(slave.local)
        stranger.bind(LOOPBACK)
        rng = np.random.default_rng(3)
        intruder = LinkSession(TYPE_COMMAND, TYPE_FEEDBACK)  # valid packets, wrong source
        for i in range(5):
            master.send_bytes(random_command_bytes(master_s, rng, i))
            stranger.sendto(random_command_bytes(intruder, rng, 100 + i), slave.local)
        stranger.sendto(b"garbage", slave.local)
        _wait(slave)
        newest = None
        for _ in range(50):  # loopback delivers at once; a few polls gather all eleven
            newest = slave.poll(10) or newest
            if slave.stats.accepted + slave.stats.rejected["foreign_source"] >= 11:
                break
            select.select((slave.fileno(),), (), (), 0.01)
        assert newest.header.seq == 5 and slave.stats.accepted >= 1
        assert slave.stats.rejected["foreign_source"] == 6 and slave.stats.lost == 0
        assert slave.poll(11) is None  # drained
    assert slave.fileno() == -1 and master.fileno() == -1  # closed


def test_endpoint_counts_a_send_that_fails_and_does_not_raise():
    master_s, _ = make_pair(None)
    with LinkEndpoint(LOOPBACK, ("127.0.0.1", 9), master_s) as master:
        master._sock.close()  # a socket that can no longer send
        assert master.send_bytes(b"x") is False and master.send_errors == 1


def test_session_window_constant_matches_the_stats():
    assert SUCCESS_WINDOW_CYCLES == 100


def _poll_until(endpoint, accepted: int, t_ns: int):
    newest = None
    for _ in range(50):
        newest = endpoint.poll(t_ns) or newest
        if endpoint.stats.accepted >= accepted:
            break
        select.select((endpoint.fileno(),), (), (), 0.01)
    return newest


@pytest.mark.parametrize("discard", [False, True])
def test_what_arrived_before_the_loop_is_discarded_unseen_so_a_full_buffer_counts_no_loss(discard):
    """A peer sending while this side starts up overflows a small socket buffer: the kernel drops datagrams.
    Polled as they are, that is a sequence gap (lost); discarded before the first cycle, the session starts at
    the first packet after it and counts nothing lost."""
    master_s, slave_s = make_pair(None)
    with LinkEndpoint(LOOPBACK, None, slave_s) as slave, LinkEndpoint(LOOPBACK, None, master_s) as master:
        slave._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)  # a few datagrams fit
        slave.set_peer(master.local)
        master.set_peer(slave.local)
        rng = np.random.default_rng(4)
        for i in range(200):
            master.send_bytes(random_command_bytes(master_s, rng, i))
        _wait(slave)
        if discard:
            dropped = slave.discard_pending()
            assert 0 < dropped < 200 and slave.stats.accepted == 0
            assert slave.discard_pending() == 0  # nothing left
        for i in range(200, 203):
            master.send_bytes(random_command_bytes(master_s, rng, i))
            _wait(slave)
            _poll_until(slave, slave.stats.accepted + 1, i)
        if discard:
            assert slave.stats.accepted == 3 and slave.stats.lost == 0
        else:
            assert slave.stats.lost > 0  # the datagrams the kernel dropped, counted as the link's loss
