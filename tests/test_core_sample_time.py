"""A side's core differences the joint angles over the time the devices sampled them (SideSensing.sample_t_ns),
not over the wrapper's read times: a read that brought no new angles (the device's answer came a cycle late)
neither zeroes the velocity in that cycle nor doubles it in the next."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.controllers.side_io import CoreRequests, SideSensing

from core_helpers import PERIOD_NS, ZERO6, home_q, make_core


def _ramp_velocities(side: str, with_sample_time: bool, late_every: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(the core's velocity each cycle, the true one): the joints on a constant-velocity ramp, every
    `late_every`-th read bringing no new angles (the last ones again, their sample time unchanged)."""
    core = make_core(side)
    q0 = home_q(core)
    v = np.linspace(-0.2, 0.2, len(q0))
    core.configure(SideSensing(0, q0.copy(), ZERO6.copy(), False, "", 0))
    sampled_k = 0
    out = []
    for k in range(1, 120):
        if k % late_every:
            sampled_k = k  # a fresh answer, sampled at this cycle's command time
        q = q0 + v * sampled_k * PERIOD_NS * 1e-9
        s = SideSensing(k * PERIOD_NS, q, ZERO6.copy(), False, "", sampled_k * PERIOD_NS if with_sample_time else None)
        core.step(s, None, CoreRequests())
        out.append(core.velocity.v.copy())
    return np.array(out), v


@pytest.mark.parametrize("side", ["master", "slave"])
def test_late_reads_keep_the_velocity_of_a_ramp_when_the_sample_time_is_given(side):
    dq, v = _ramp_velocities(side, with_sample_time=True)
    settled = dq[60:]
    np.testing.assert_allclose(settled, np.broadcast_to(v, settled.shape), atol=1e-6)


@pytest.mark.parametrize("side", ["master", "slave"])
def test_without_the_sample_time_late_reads_make_the_velocity_chatter(side):
    # the same reads differenced over the read times: the velocity dips at each late read and overshoots at
    # the next (what the sample time removes)
    dq, v = _ramp_velocities(side, with_sample_time=False)
    j = int(np.argmax(np.abs(v)))
    settled = dq[60:, j] / v[j]
    assert settled.min() < 0.85 and settled.max() > 1.05  # -20 % / +10 % at a 200 Hz cut-off


def test_a_read_with_the_same_sample_time_keeps_the_estimate_and_the_time_base():
    core = make_core("slave")
    q0 = home_q(core)
    core.configure(SideSensing(0, q0.copy(), ZERO6.copy(), False, "", 0))
    q1 = q0 + 1e-3
    core.step(SideSensing(PERIOD_NS, q1, ZERO6.copy(), False, "", PERIOD_NS), None, CoreRequests())
    v1 = core.velocity.v.copy()
    core.step(SideSensing(2 * PERIOD_NS, q1.copy(), ZERO6.copy(), False, "", PERIOD_NS), None, CoreRequests())
    np.testing.assert_array_equal(core.velocity.v, v1)
    assert core.velocity.t_prev_ns == PERIOD_NS
