"""A late command is carried on by its twist while the link holds (command_hold.py), not held standing still."""

from dataclasses import replace

import numpy as np
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.command_hold import extrapolated
from teleop.controllers.link_loss import LinkFreshness
from teleop.controllers.messages import CommandMessage
from teleop.controllers.side_io import CoreRequests

from core_helpers import configs, home_q, make_core, sensing

DT = 1e-3


def command(p, q, twist):
    return CommandMessage(np.array(p, dtype=float), np.array(q, dtype=float), None, True, np.array(twist, dtype=float),
                          None, np.zeros(6))


@pytest.mark.parametrize("horizon_s", [1e-3, 4e-3, 9e-3])
def test_the_pose_moves_on_exactly_for_a_constant_twist(horizon_s):
    rng = np.random.default_rng(7)
    q0 = quat.normalize(rng.normal(size=4))
    twist = np.concatenate((rng.normal(0, 0.3, 3), rng.normal(0, 1.0, 3)))
    c = command((0.3, -0.1, 0.2), q0, twist)
    out = extrapolated(c, horizon_s)
    np.testing.assert_allclose(out.p_master_m, c.p_master_m + twist[:3] * horizon_s, rtol=0, atol=1e-15)
    # a constant world-frame w turns Q by exp(h w) on the left, whatever the number of steps it is split into
    stepwise = q0
    for _ in range(10):
        stepwise = quat.integrate_world(stepwise, twist[3:], horizon_s / 10)
    np.testing.assert_allclose(out.quat_master, stepwise, atol=1e-12)
    assert abs(np.linalg.norm(out.quat_master) - 1.0) < 1e-12
    assert (out.psi_rad, out.engage, out.quat_head) == (c.psi_rad, c.engage, c.quat_head)
    assert out.twist_master is c.twist_master and out.energy_in_j is c.energy_in_j
    assert c.p_master_m.tolist() == [0.3, -0.1, 0.2]  # the held command itself is not changed


def test_nothing_to_carry_returns_the_command_itself():
    c = command((0.3, 0.0, 0.2), (1, 0, 0, 0), (0.1, 0, 0, 0, 0, 0.2))
    assert extrapolated(c, 0.0) is c
    still = command((0.3, 0.0, 0.2), (1, 0, 0, 0), np.zeros(6))
    assert extrapolated(still, 5e-3) is still
    bad = command((0.3, 0.0, 0.2), (1, 0, 0, 0), (np.nan, 0, 0, 0, 0, 0))
    assert extrapolated(bad, 5e-3) is bad  # a non-finite twist never moves the pose


def test_the_carry_grows_while_holding_then_stays_put_and_is_zero_when_fresh():
    fresh = LinkFreshness(stop_cycles=20, fade_cycles=20, damping_cycles=10)
    assert fresh.hold_cycles == 0  # nothing received yet
    fresh.update(True)
    assert fresh.hold_cycles == 0
    carries = []
    for _ in range(25):
        fresh.update(False)
        carries.append(fresh.hold_cycles)
    assert carries == [1, 2, 3, 4, 5, 6, 7, 8, 9] + [9] * 16
    fresh.update(True)
    assert fresh.hold_cycles == 0


def _desired_track(extrapolate: bool, dropped) -> np.ndarray:
    """The slave's desired tool position [m] per cycle, the master's reference moving at a constant velocity,
    its commands of the cycles in `dropped` lost."""
    _, slave = configs()
    core = make_core("slave", link_loss=replace(slave.link_loss, extrapolate_hold=extrapolate))
    q = home_q(core)
    core.configure(sensing(0, q))
    v = np.array((0.05, -0.02, 0.03))  # m/s, master base
    p0 = np.array((0.3, 0.1, 0.2))
    track = []
    for k in range(1, 60):
        c = command(p0 + v * k * DT, quat.IDENTITY, np.concatenate((v, np.zeros(3))))
        core.step(sensing(k, q), None if k in dropped else c, CoreRequests())
        track.append(core.floats("/slave/desired:p_m").copy())
    return np.array(track)


def test_a_slave_whose_commands_come_late_follows_as_if_none_were_lost():
    dropped = set(range(21, 60, 2)) | {40, 42, 44}  # every other one, and a run of three
    smooth = _desired_track(True, set())
    carried = _desired_track(True, dropped)
    held = _desired_track(False, dropped)
    np.testing.assert_allclose(carried[25:], smooth[25:], atol=1e-12)  # the velocity is constant: exact
    # held as it is, the reference stands still a cycle and then jumps two: its second difference is v dt / dt^2
    step = 0.05 * DT
    assert np.abs(np.diff(held[25:, :], 2, axis=0)).max() > 0.5 * step
    assert np.abs(np.diff(carried[25:, :], 2, axis=0)).max() < 1e-12


def test_a_long_loss_carries_on_only_until_the_hold_ends_then_the_safe_stop_holds_still():
    _, slave = configs()
    track = _desired_track(True, set(range(30, 60)))
    policy = slave.link_loss
    damping_at = 30 + round(policy.damping_after_ms) - 1  # the cycle of the last HOLDING step
    stop_at = 30 + round(policy.stop_after_ms) - 1
    moved = np.linalg.norm(np.diff(track, axis=0), axis=1)
    k = np.arange(2, 60)  # moved[i] is the step into cycle i + 2
    assert (moved[(k >= 30) & (k < damping_at)] > 1e-6).all()  # carried on while holding
    assert (moved[(k > damping_at) & (k < stop_at)] < 1e-12).all()  # damping: where the carry ended, no jump back
