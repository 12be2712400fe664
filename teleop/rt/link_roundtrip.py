"""The link's communication test, in the manner of the FCI's: one side sends a command packet every cycle and
waits for the echo side's feedback; success is a reply within the cycle; the round trip comes from the echo
fields (the echo side's own time between arrival and reply is taken out). Used by `teleop diag link` and
`teleop bench link`. Waiting is select() on the endpoint's socket, no threads."""

from __future__ import annotations

import select
import time

import numpy as np

from teleop.link.endpoint import LinkEndpoint

WARNING_BELOW = 0.95  # success rate under which the link is graded "warning"
INSUFFICIENT_BELOW = 0.90  # and "insufficient" (a check failed: exit code 1)
LATE_GRACE_NS = 1_000_000_000  # replies still awaited after the last cycle, before the rest counts as lost

_P = np.zeros(3)
_Q = np.array((1.0, 0.0, 0.0, 0.0))
_W = np.zeros(6)


def grade(success_rate: float) -> str:
    if success_rate < INSUFFICIENT_BELOW:
        return "insufficient"
    return "warning" if success_rate < WARNING_BELOW else "ok"


def probe(endpoint: LinkEndpoint, n_cycles: int, period_ns: int) -> dict:
    """n_cycles of: send a command, wait for its echo until the cycle's end. The endpoint sends commands and
    receives feedback. Returns counts, the echo-based RTT and the wall round trip (send call to decoded reply)."""
    session = endpoint.session
    fd = endpoint.fileno()
    answered_in_cycle = 0
    first_seq = session.seq + 1
    answered: set[int] = set()
    wall_ns = np.zeros(n_cycles, dtype=np.int64)
    n_wall = 0
    rtt_before = session.stats.rtt_count
    t0 = time.monotonic_ns()
    for k in range(n_cycles):
        session.pack_command(0, _P, _Q, _P, _P, None, False)
        t_send = time.monotonic_ns()
        # a reply has a whole period, even in a cycle that starts late (a descheduled process catching up)
        deadline = max(t0 + (k + 1) * period_ns, t_send + period_ns)
        endpoint.send_bytes(session.stamp(t_send))
        seq = session.seq
        while True:
            now = time.monotonic_ns()
            if now >= deadline:
                break
            if seq in answered:  # answered: sleep out the cycle
                time.sleep((deadline - now) * 1e-9)
                continue
            readable, _, _ = select.select((fd,), (), (), (deadline - now) * 1e-9)
            while readable:  # one datagram at a time: a late reply and this cycle's may be queued together
                packet = endpoint.poll(time.monotonic_ns(), end_cycle=False, max_datagrams=1)
                if packet is not None:
                    echo = packet.header.echo_seq
                    answered.add(echo)
                    if echo == seq:
                        wall_ns[n_wall] = time.monotonic_ns() - t_send
                        n_wall += 1
                        answered_in_cycle += 1
                readable, _, _ = select.select((fd,), (), (), 0)
        session.end_cycle()
    grace_end = time.monotonic_ns() + LATE_GRACE_NS
    while (now := time.monotonic_ns()) < grace_end and len(answered) < n_cycles:
        if select.select((fd,), (), (), (grace_end - now) * 1e-9)[0]:
            packet = endpoint.poll(time.monotonic_ns(), end_cycle=False, max_datagrams=1)
            if packet is not None:
                answered.add(packet.header.echo_seq)
    answered_total = sum(1 for s in answered if first_seq <= s < first_seq + n_cycles)
    stats = session.stats
    rtt_us = stats.rtt_us()[-(stats.rtt_count - rtt_before):] if stats.rtt_count > rtt_before else np.zeros(0)
    success = answered_in_cycle / n_cycles if n_cycles else 0.0
    return {"cycles": n_cycles, "success_rate": round(success, 4), "lost": n_cycles - answered_total,
            "late": answered_total - answered_in_cycle, **_percentiles("rtt", rtt_us),
            **_percentiles("wall_rtt", wall_ns[:n_wall] * 1e-3), "rejected": dict(stats.rejected),
            "duplicate": stats.duplicate, "reordered": stats.reordered, "send_errors": endpoint.send_errors,
            "grade": grade(success)}


def _percentiles(name: str, us: np.ndarray) -> dict:
    if us.size == 0:
        return {f"{name}_p50_us": None, f"{name}_p99_us": None, f"{name}_max_us": None}
    return {f"{name}_p50_us": round(float(np.percentile(us, 50)), 1),
            f"{name}_p99_us": round(float(np.percentile(us, 99)), 1), f"{name}_max_us": round(float(us.max()), 1)}


def serve_once(endpoint: LinkEndpoint) -> int:
    """Answer every command waiting on the echo side's socket with a feedback packet, each at once (one
    datagram read at a time, so two that queued up while this process was descheduled are both answered).
    Returns how many were answered."""
    session = endpoint.session
    answered = 0
    while True:
        packet = endpoint.poll(time.monotonic_ns(), max_datagrams=1)
        if packet is None:
            if not select.select((endpoint.fileno(),), (), (), 0)[0]:
                return answered
            continue
        session.pack_feedback(0, _W, _P, _Q, _P, _Q, 0)
        endpoint.send_bytes(session.stamp(time.monotonic_ns()))
        answered += 1
