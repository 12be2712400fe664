"""The link between two real processes through the impairment proxy (a third process, `teleop link-proxy`) on
loopback: what each side counts is what the proxy did, the graded reaction comes at the configured times, and
the slave re-engages after a loss through the clutch without a jump."""

import json
import multiprocessing as mp
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from teleop.controllers.engagement import Clutch
from teleop.controllers.slave_params import EngagementParams
from teleop.link.endpoint import LinkEndpoint
from teleop.controllers.link_loss import DAMPING, HOLDING, LOST, OK, STATE_CODES, LossPolicy
from teleop.link.packets import TYPE_COMMAND, TYPE_FEEDBACK
from teleop.link.session import LinkSession

PERIOD_NS = 1_000_000
MASTER_SEND_CYCLES = 900
PAUSE = range(400, 460)  # the master sends nothing for these 60 cycles: the slave must stop, then re-engage
SLAVE_PAUSE = range(700, 760)  # and the slave sends no feedback for these: the master fades the force out
MASTER_CYCLES = 1300  # it keeps listening after its last command
SLAVE_START_CYCLE = 30  # the slave starts once the proxy knows its client
SLAVE_CYCLES = 1100
SPEED_M_S = 0.05  # the master's handle moves along x
POLICY = LossPolicy(damping_after_ms=10.0, stop_after_ms=20.0, fade_ms=10.0, damping_n_m_s_per_rad=2.0)
IMPAIRMENTS = ["--delay-ms", "2", "--jitter-ms", "0.3", "--loss", "0.03", "--duplicate", "0.03", "--reorder", "0.03",
               "--corrupt", "0.02", "--seed", "11"]


def _sleep_until(t_ns):
    while (d := t_ns - time.monotonic_ns()) > 0:
        time.sleep(d * 1e-9)


def _summary(endpoint):
    s = endpoint.stats
    return {"sent": endpoint.session.seq, "lost": s.lost, "first": s.first_seq, "newest": s.newest_seq,
            "reordered": s.reordered, "duplicate": s.duplicate, "rejected": dict(s.rejected)}


def _master(endpoint, t0, pipe):
    q = np.array((1.0, 0.0, 0.0, 0.0))
    zero = np.zeros(3)
    session = endpoint.session
    fresh = POLICY.freshness(PERIOD_NS)
    gains = []
    for k in range(MASTER_CYCLES):
        _sleep_until(t0 + k * PERIOD_NS)
        now = time.monotonic_ns()
        fresh.update(endpoint.poll(now) is not None)
        gains.append((fresh.age_cycles, fresh.gain))
        if k < MASTER_SEND_CYCLES and k not in PAUSE:
            p = np.array((SPEED_M_S * k * PERIOD_NS * 1e-9, 0.0, 0.0))
            session.pack_command(fresh.code, p, q, np.array((SPEED_M_S, 0.0, 0.0)), zero, None, True)
            endpoint.send_bytes(session.stamp(time.monotonic_ns()))
    pipe.send((_summary(endpoint), gains))


def _slave(endpoint, t0, pipe):
    session = endpoint.session
    fresh = POLICY.freshness(PERIOD_NS)
    clutch = Clutch(EngagementParams())
    clutch.hold(np.array((0.3, 0.0, 0.5)), np.array((1.0, 0.0, 0.0, 0.0)))
    last = None
    log = []  # per cycle: time, state code, age, desired x, master x used (nan: none)
    zero6 = np.zeros(6)
    for k in range(SLAVE_START_CYCLE, SLAVE_START_CYCLE + SLAVE_CYCLES):
        _sleep_until(t0 + k * PERIOD_NS)
        now = time.monotonic_ns()
        packet = endpoint.poll(now)
        state = fresh.update(packet is not None)
        if packet is not None:
            last = packet.payload
        use = last if state != LOST else None
        if use is None:
            p_d, q_d = clutch.update(False, clutch.p_hold, clutch.quat_hold)
        else:
            p_d, q_d = clutch.update(use.engage, use.p_master_m, use.quat_master)
        log.append((now, STATE_CODES[state], fresh.age_cycles, float(p_d[0]),
                    float(use.p_master_m[0]) if use is not None else float("nan")))
        if k not in SLAVE_PAUSE:
            session.pack_feedback(fresh.code, zero6, p_d, q_d, p_d, q_d, 0)
            endpoint.send_bytes(session.stamp(time.monotonic_ns()))
    pipe.send((_summary(endpoint), log))


@pytest.fixture
def proxy_setup():
    """The slave's and master's endpoints and the proxy process between them; everything closed after."""
    slave = LinkEndpoint(("127.0.0.1", 0), ("127.0.0.1", 9), LinkSession(TYPE_FEEDBACK, TYPE_COMMAND))
    proxy = subprocess.Popen([sys.executable, "-m", "teleop.rt.cli", "link-proxy", "--listen", "127.0.0.1:0",
                              "--forward", f"127.0.0.1:{slave.local[1]}", "--json", *IMPAIRMENTS],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    master = None
    try:
        line = proxy.stderr.readline()
        assert "listening on 127.0.0.1:" in line, line + proxy.stderr.read()
        proxy_address = ("127.0.0.1", int(line.split("listening on 127.0.0.1:")[1].split(",")[0]))
        slave.set_peer(proxy_address)
        master = LinkEndpoint(("127.0.0.1", 0), proxy_address, LinkSession(TYPE_COMMAND, TYPE_FEEDBACK))
        yield master, slave, proxy
    finally:
        if proxy.poll() is None:
            proxy.kill()
        proxy.wait(timeout=10)
        proxy.stdout.close()
        proxy.stderr.close()
        slave.close()
        if master is not None:
            master.close()


def test_counters_match_the_proxy_and_loss_is_graded_and_recovered_without_jump(proxy_setup):
    master, slave, proxy = proxy_setup
    ctx = mp.get_context("fork")
    t0 = time.monotonic_ns() + 200_000_000
    pipes = [ctx.Pipe(duplex=False) for _ in range(2)]
    procs = [ctx.Process(target=_master, args=(master, t0, pipes[0][1]), daemon=True),
             ctx.Process(target=_slave, args=(slave, t0, pipes[1][1]), daemon=True)]
    try:
        for p in procs:
            p.start()
        for _, w in pipes:
            w.close()
        master_stats, gains = pipes[0][0].recv() if pipes[0][0].poll(30) else pytest.fail("master hung")
        slave_stats, log = pipes[1][0].recv() if pipes[1][0].poll(30) else pytest.fail("slave hung")
    finally:
        for p in procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()
                p.join()
        for r, _ in pipes:
            r.close()
    time.sleep(0.1)  # the proxy has flushed everything (delay 2 ms, held datagrams 20 ms)
    proxy.send_signal(signal.SIGTERM)
    report = json.loads(proxy.communicate(timeout=10)[0])
    assert report["foreign"] == 0 and report["in_flight"] == 0

    # what each receiver counted is what the proxy did in its direction
    for stats, d in ((slave_stats, report["to_server"]), (master_stats, report["to_client"])):
        sender_sent = master_stats["sent"] if d is report["to_server"] else slave_stats["sent"]
        assert d["received"] == sender_sent - (report["no_client"] if d is report["to_client"] else 0)
        unseen = stats["lost"] + (stats["first"] - 1) + (sender_sent - stats["newest"])
        assert unseen == d["lost"] + d["corrupted"] + (report["no_client"] if d is report["to_client"] else 0)
        assert stats["reordered"] == d["reordered"] and stats["duplicate"] == d["duplicated"]
        assert sum(stats["rejected"].values()) == d["corrupted"] and stats["rejected"]["foreign_source"] == 0
        assert min(d["lost"], d["corrupted"], d["reordered"], d["duplicated"]) > 0  # each impairment happened

    # the graded reaction, at the configured ages and times
    log = np.array(log)
    t_ns, state, age, p_d, p_used = log[:, 0], log[:, 1], log[:, 2], log[:, 3], log[:, 4]
    code = {v: k for k, v in STATE_CODES.items()}
    expected = [OK if a == 0 else HOLDING if a < 10 else DAMPING if a < 20 else LOST for a in age]
    assert [code[s] for s in state] == expected
    first_fresh = np.flatnonzero(age == 0)[0]  # before it the slave had nothing yet (LOST from the start)
    stop = first_fresh + np.flatnonzero(state[first_fresh:] == STATE_CODES[LOST])
    assert stop.size, "the 60 ms pause must end in the safe stop"
    first_stop = stop[0]
    last_fresh = np.flatnonzero(age[:first_stop] == 0)[-1]
    assert first_stop - last_fresh == 20  # cycles
    # in time: from the last fresh cycle's deadline (it woke at or after it) to the stop's wake-up
    waited_ms = (t_ns[first_stop] - (t0 + (SLAVE_START_CYCLE + last_fresh) * PERIOD_NS)) * 1e-6
    assert 20.0 <= waited_ms < 20.0 + 80.0  # loosely bounded above: this machine is shared
    # the master fades the displayed force during the slave's pause: 1 until 10 ms, to 0 over the next 10
    ages, gain = np.array(gains).T
    assert ages.max() >= 20
    assert np.all(gain[ages < 10] == 1.0) and np.all(gain[ages >= 20] == 0.0)
    fading = (ages >= 10) & (ages < 20)
    assert fading.any() and np.allclose(gain[fading], 1.0 - (ages[fading] - 9) / 10)

    # recovery: the first command after the stop re-anchors the clutch: the desired pose does not move then,
    # and afterwards it follows the master's motion from there
    back = first_stop + np.flatnonzero(state[first_stop:] == STATE_CODES[OK])[0]
    assert p_d[back] == p_d[back - 1]
    # 50 cycles on, or the last before a later stop (a stall of the loaded machine re-anchors the clutch again)
    stops_after = np.flatnonzero(state[back:] == STATE_CODES[LOST])
    later = back + min(50, stops_after[0] - 1 if stops_after.size else 50)
    assert later - back >= 10, "the slave must follow for a while after re-engaging"
    assert p_d[later] - p_d[back] == pytest.approx(p_used[later] - p_used[back], abs=1e-12)
    assert p_used[later] - p_used[back] > 0.0
    # nothing the proxy did moved the command backwards: reordered, duplicated or corrupted packets changed nothing
    assert np.all(np.diff(p_d) >= -1e-15)
