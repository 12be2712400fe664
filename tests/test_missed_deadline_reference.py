"""After missed deadlines the slave differences its joint reference over the periods that passed, not over one."""

import numpy as np

from teleop.controllers import quaternion as quat
from teleop.controllers.messages import CommandMessage
from teleop.controllers.side_io import CoreRequests

from core_helpers import home_q, make_core, sensing

DT = 1e-3
V = np.array((0.04, -0.02, 0.03))  # the master's reference velocity [m/s], master base


def _command(k: int) -> CommandMessage:
    return CommandMessage(np.array((0.3, 0.1, 0.2)) + V * k * DT, quat.IDENTITY.copy(), None, True,
                          np.concatenate((V, np.zeros(3))), None, np.zeros(6))


def _run(cycles, periods_told):
    """The slave's joint reference velocity dq_d after each step; `cycles` are the master's cycles whose commands
    the slave steps on (a gap: deadlines it missed), periods_told(gap) what the wrapper tells the core."""
    core = make_core("slave")
    q = home_q(core)
    core.configure(sensing(0, q))
    out, prev = [], 0
    for k in cycles:
        core.step(sensing(k, q), _command(k), CoreRequests(periods=periods_told(k - prev)))
        out.append(core.pipeline.dq_d.copy())
        prev = k
    return np.array(out)


def test_a_missed_deadline_leaves_the_reference_velocity_as_it_was():
    every = list(range(1, 80))
    skipping = [k for k in every if k not in (50, 51, 60)]  # one missed deadline, then two, then one
    at = [skipping.index(k) for k in (52, 61)]  # the steps after the gaps
    smooth = _run(every, lambda gap: gap)
    told = _run(skipping, lambda gap: gap)
    untold = _run(skipping, lambda gap: 1)  # as before: each step taken for one period
    for i in at:
        k = skipping[i]
        reference = smooth[every.index(k)]
        assert np.abs(reference).max() > 1e-3  # the arm's joints do move
        np.testing.assert_allclose(told[i], reference, rtol=0.05, atol=1e-4)
        # over one period the same motion is two or three times as fast
        assert np.linalg.norm(untold[i]) > 1.8 * np.linalg.norm(reference)

