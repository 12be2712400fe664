"""The operator's swivel angle as the master sends it: the slave's psi definition from tracked positions, mapped
through the clutch's rotation, held near the singularities and rate limited so that it never jumps; the
simulated arm whose elbow it reads, and the simulated tracker's bytes through the driver."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleop.controllers.operator_swivel import ElbowParams, OperatorSwivel
from teleop.controllers.swivel import slew_angle, swivel_angle, wrap_angle
from teleop.drivers.elbow_tracker import ElbowTracker
from teleop.drivers.elbow_tracker_config import ElbowTrackerConfig
from teleop.errors import ConfigError
from teleop.schema import build
from teleop.sim_hw.elbow_tracker_sim import ElbowTrackerSim
from teleop.sim_hw.operator_arm import ArmGeometry, OperatorArm

PERIOD_NS = 1_000_000
DT = PERIOD_NS * 1e-9


def rotation(rv):
    rv = np.asarray(rv, float)
    angle = np.linalg.norm(rv)
    if angle < 1e-12:
        return np.eye(3)
    k = rv / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def elbow_at(s, w, v, psi, lu=0.3, lf=0.27):
    """Hand-built geometry: the elbow on the circle of the two lengths at angle psi about S-W from the plane of
    (S-W, v), psi positive turning v's projection toward (S-W) x v's."""
    s, w, v = map(np.asarray, (s, w, v))
    u = (w - s) / np.linalg.norm(w - s)
    L = np.linalg.norm(w - s)
    c = (lu**2 - lf**2 + L**2) / (2 * L)
    r = math.sqrt(lu**2 - c**2)
    e1 = v - (v @ u) * u
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    return s + c * u + r * (math.cos(psi) * e1 + math.sin(psi) * e2)


S0 = np.array([0.0, -0.25, 0.35])
W0 = np.array([0.30, 0.05, 0.0])


@pytest.mark.parametrize("psi", [-2.5, -0.7, 0.0, 0.4, 1.9, math.pi])
def test_first_sample_gives_the_hand_computed_swivel(psi):
    e = elbow_at(S0, W0, (0, 0, 1), psi)
    assert np.linalg.norm(e - S0) == pytest.approx(0.3) and np.linalg.norm(W0 - e) == pytest.approx(0.27)
    swivel = OperatorSwivel(ElbowParams())
    got = swivel.update(tuple(S0), tuple(e), tuple(W0), True, PERIOD_NS)
    assert wrap_angle(got - psi) == pytest.approx(0.0, abs=1e-12) and not swivel.held


@pytest.mark.parametrize("rotation_slave_master", [(0.0, 0.0, math.pi / 2), (0.3, -1.1, 0.7)])
def test_psi_is_the_slaves_definition_through_the_clutch_rotation(rotation_slave_master):
    """An arm built in the slave's frame about the slave's reference vector, seen in the master's frame
    (p_master = R_sm^T p_slave), gives the psi the slave itself would compute."""
    v_slave = np.array([0.2, 0.1, 1.0])
    R_sm = rotation(rotation_slave_master)
    rng = np.random.default_rng(4)
    for _ in range(20):
        psi = rng.uniform(-3, 3)
        s, w = rng.normal(size=3) * 0.03, rng.normal(size=3) * 0.03 + (0.35, 0.1, -0.1)
        e = elbow_at(s, w, v_slave, psi)
        assert swivel_angle(s, e, w, v_slave) == pytest.approx(psi, abs=1e-9)
        swivel = OperatorSwivel(ElbowParams(reference_vector_slave=tuple(v_slave),
                                            rotation_slave_master=rotation_slave_master))
        to_master = R_sm.T
        got = swivel.update(tuple(to_master @ s), tuple(to_master @ e), tuple(to_master @ w), True, PERIOD_NS)
        assert wrap_angle(got - psi) == pytest.approx(0.0, abs=1e-9)


def test_swinging_elbow_is_followed_at_its_rate_by_finite_differences():
    """Below max_rate the sent psi moves per cycle by exactly the elbow's swing per cycle (phi' dt)."""
    rate = 1.2  # rad/s, below max_rate_rad_s = 3
    swivel = OperatorSwivel(ElbowParams())
    sent = []
    for k in range(400):
        psi = 0.2 + rate * k * DT
        sent.append(swivel.update(tuple(S0), tuple(elbow_at(S0, W0, (0, 0, 1), psi)), tuple(W0), True, PERIOD_NS))
    np.testing.assert_allclose(np.diff(sent), rate * DT, rtol=1e-9)


def test_a_step_of_the_operators_psi_is_slewed_at_max_rate():
    params = ElbowParams(max_rate_rad_s=2.0)
    swivel = OperatorSwivel(params)
    swivel.update(tuple(S0), tuple(elbow_at(S0, W0, (0, 0, 1), 0.0)), tuple(W0), True, PERIOD_NS)
    e = tuple(elbow_at(S0, W0, (0, 0, 1), 1.0))
    sent = [swivel.update(tuple(S0), e, tuple(W0), True, PERIOD_NS) for _ in range(600)]
    steps = np.diff([0.0] + sent)
    assert steps.max() == pytest.approx(2.0 * DT) and steps.min() >= 0.0
    assert sent[499] == pytest.approx(1.0) and sent[-1] == pytest.approx(1.0)  # 1 rad at 2 rad/s: 0.5 s


def test_wrist_passing_under_the_shoulder_holds_psi_and_never_jumps():
    """The wrist moves across the vertical through the shoulder (S-W parallel to v = z): psi is undefined there
    and the raw value flips by ~pi; the sent psi holds inside singular_distance_m, then slews, never jumping."""
    params = ElbowParams(singular_distance_m=0.03, max_rate_rad_s=3.0)
    swivel = OperatorSwivel(params)
    arm = OperatorArm(ArmGeometry(p_shoulder_m=(0.0, 0.0, 0.45), anatomical_reference=(1.0, 0.0, 0.0)),
                      ((0.0, 0.8),))
    sent, raw, held = [], [], []
    for k in range(2000):
        x = -0.10 + 0.2 * k / 1999  # 10 cm either side of the line under the shoulder, through it exactly
        s, e, w = arm.points(k * DT, (x, 0.0, 0.0))
        sent.append(swivel.update(s, e, w, True, PERIOD_NS))
        raw.append(swivel_angle(s, e, w, (0, 0, 1)))
        held.append(swivel.held)
    sent, raw, held = np.array(sent), np.array(raw), np.array(held)
    assert np.all(np.isfinite(sent))
    assert np.max(np.abs(np.diff(np.unwrap(raw)))) > 1.0  # the operator's own psi does jump there
    assert np.max(np.abs([wrap_angle(b - a) for a, b in zip(sent, sent[1:])])) <= 3.0 * DT + 1e-12
    xs = -0.10 + 0.2 * np.arange(2000) / 1999
    assert held[np.abs(xs) < 0.02].all() and not held[np.abs(xs) > 0.05].any()
    # held means unchanged
    i = np.flatnonzero(held)
    assert np.all(np.diff(sent[i[0]:i[-1] + 1]) == 0.0)


def test_exactly_singular_points_give_no_nan_and_hold():
    swivel = OperatorSwivel(ElbowParams())
    assert swivel.update((0, 0, 0.4), (0, 0, 0.1), (0, 0, 0), True, PERIOD_NS) is None  # stretched + along v
    assert swivel.update((0, 0, 0), (0, 0, 0), (0, 0, 0), True, PERIOD_NS) is None  # all points equal
    first = swivel.update(tuple(S0), tuple(elbow_at(S0, W0, (0, 0, 1), 0.5)), tuple(W0), True, PERIOD_NS)
    assert first == pytest.approx(0.5)
    assert swivel.update(tuple(W0), tuple(W0), tuple(W0), True, PERIOD_NS) == first and swivel.held


def test_no_fresh_sample_holds_and_none_before_the_first():
    swivel = OperatorSwivel(ElbowParams())
    e = tuple(elbow_at(S0, W0, (0, 0, 1), -1.0))
    assert swivel.update(tuple(S0), e, tuple(W0), False, PERIOD_NS) is None
    psi = swivel.update(tuple(S0), e, tuple(W0), True, PERIOD_NS)
    other = tuple(elbow_at(S0, W0, (0, 0, 1), 1.0))
    assert swivel.update(tuple(S0), other, tuple(W0), False, PERIOD_NS) == psi  # stale: the old value held
    swivel.reset()
    assert swivel.update(tuple(S0), other, tuple(W0), False, PERIOD_NS) is None


def test_slew_angle_goes_the_short_way_across_pi():
    assert slew_angle(3.1, -3.1, 0.01) == pytest.approx(3.11)
    assert slew_angle(3.1, -3.1, 1.0) == pytest.approx(-3.1)
    assert slew_angle(-3.1, 3.1, 0.05) == pytest.approx(wrap_angle(-3.15))
    assert slew_angle(0.0, 0.5, 0.0) == 0.0


def test_elbow_params_refuse_bad_values_naming_the_key():
    with pytest.raises(ConfigError, match=r"elbow\.max_rate_rad_s = -1.*> 0"):
        build(ElbowParams, {"max_rate_rad_s": -1.0}, "master.toml", "elbow")
    with pytest.raises(ConfigError, match=r"reference_vector_slave"):
        build(ElbowParams, {"reference_vector_slave": [0.0, 0.0, 0.0]}, "master.toml", "elbow")


# --- the simulated arm and tracker ---------------------------------------------------------------------------

def test_arm_keeps_its_segment_lengths_and_swivels_about_shoulder_wrist():
    arm = OperatorArm(ArmGeometry(p_shoulder_m=tuple(S0)), ((0.0, -0.5), (1.0, 0.9)))
    v = (0.0, 0.0, 1.0)
    offset = None
    for t in np.linspace(0, 1, 21):
        s, e, w = map(np.array, arm.points(t, tuple(W0)))
        assert np.linalg.norm(e - s) == pytest.approx(0.30) and np.linalg.norm(w - e) == pytest.approx(0.27)
        diff = wrap_angle(swivel_angle(s, e, w, v) - arm.phi(t))
        offset = diff if offset is None else offset
        assert diff == pytest.approx(offset, abs=1e-9)  # psi = phi + const while S-W is fixed
    phi = arm.phi_for_psi(tuple(W0), 0.3, v)
    assert swivel_angle(S0, arm.elbow(tuple(W0), phi), W0, v) == pytest.approx(0.3, abs=1e-12)
    assert arm.phi(0.5) == pytest.approx(0.2)  # minimum jerk: halfway at half time


def test_simulated_tracker_bytes_through_the_driver_give_the_arms_psi():
    rv = (0.0, 0.4, -0.2)
    arm = OperatorArm(ArmGeometry(p_shoulder_m=tuple(S0)), ((0.0, 0.7),))
    sim = ElbowTrackerSim(arm, rotation_master_tracker=rv, rate_hz=250.0, noise_m=0.0)
    driver = ElbowTracker(ElbowTrackerConfig(tracker_host="127.0.0.1", local_port=0, rotation_master_tracker=rv))
    swivel = OperatorSwivel(ElbowParams())
    sent = 0
    for k in range(20):
        data = sim.sample(k * PERIOD_NS, tuple(W0))
        if data is not None:
            sent += 1
            assert driver.receive(data, k * PERIOD_NS)
        r = driver.read(k * PERIOD_NS, PERIOD_NS)
        psi = swivel.update(r.p_shoulder_m, r.p_elbow_m, r.p_wrist_m, r.fresh, PERIOD_NS)
    assert sent == 5  # 250 Hz over 20 ms
    np.testing.assert_allclose(r.p_wrist_m, W0, atol=1e-6)  # f32 on the wire
    s, e, w = arm.points(0.0, tuple(W0))
    assert psi == pytest.approx(swivel_angle(s, e, w, (0, 0, 1)), abs=1e-5)
