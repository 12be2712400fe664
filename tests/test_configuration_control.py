"""Configuration control: Newton on x_E = [p, orientation, psi] reaches targets across the workspace of both
models, gives the same q for the same target whatever the history, stays finite, bounded and damped at the
algorithmic singularities, and never leaves the joint limits."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.configuration_control import ConfigurationControl
from teleop.controllers.slave_kinematics import SlaveKinematics
from teleop.controllers.slave_params import SwivelParams
from teleop.controllers.swivel import wrap_angle
from teleop.errors import UnsafeCommand
from teleop.rt.config import load_slave_config

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = {"srs7": ROOT / "config" / "slave.toml", "iiwa_like7": ROOT / "tests" / "models" / "iiwa_like7.toml"}
TIGHT = dict(tolerance_m=1e-11, tolerance_rad=1e-11)


@pytest.fixture(scope="module", params=sorted(CONFIGS))
def setup(request):
    cfg = load_slave_config(CONFIGS[request.param])
    kin = SlaveKinematics.from_config(cfg)
    return kin, ConfigurationControl(kin, cfg.configuration_control)


@pytest.fixture(scope="module")
def main_setup():
    cfg = load_slave_config(CONFIGS["srs7"])
    kin = SlaveKinematics.from_config(cfg)
    return kin, ConfigurationControl(kin, cfg.configuration_control)


def regular_configurations(kin, rng, n, margin=0.2, min_sigma=0.05):
    """Random q away from the joint limits (margin [rad]) and from every singularity of the 7x7 Jacobian."""
    out = []
    while len(out) < n:
        q = rng.uniform(kin.q_min + margin, kin.q_max - margin)
        state = kin.evaluate(q)
        if state.swivel_distance_m > 2 * kin.singular_distance_m and np.linalg.svd(state.jacobian, compute_uv=False)[-1] > min_sigma:
            out.append(q)
    return out


def regular_start(kin, cc, rng, q, spread):
    """q moved by up to `spread` [rad] per joint, inside the limits and not itself at a singularity (where a
    local method may be trapped: the start is the previous solution in use, never a singular guess)."""
    while True:
        start = np.minimum(np.maximum(q + rng.uniform(-spread, spread, 7), kin.q_min), kin.q_max)
        state = kin.evaluate(start)
        if (np.linalg.svd(state.jacobian, compute_uv=False)[-1] > cc.params.singular_value_threshold
                and state.swivel_distance_m > kin.singular_distance_m):
            return start


def target_of(kin, q):
    return kin.forward(q)


def residual(kin, q, target):
    """(position [m], orientation [rad], |psi| [rad]) errors of q w.r.t. target, computed independently."""
    p, q_tool, psi = kin.forward(q)
    p_t, q_t, psi_t = target
    rel = quat.positive_scalar(quat.multiply(q_t, quat.conjugate(q_tool)))
    angle = 2.0 * math.atan2(np.linalg.norm(rel[1:]), rel[0])
    return np.linalg.norm(p_t - p), angle, abs(wrap_angle(psi_t - psi))


def within_limits(kin, q):
    return bool(np.all(q >= kin.q_min) and np.all(q <= kin.q_max))


def single_iterations(cc, q, target, n):
    """n one-iteration solves in a row: every intermediate q and the results."""
    qs, results = [q], []
    for _ in range(n):
        r = cc.solve(qs[-1], *target, max_iterations=1)
        qs.append(r.q)
        results.append(r)
    return np.array(qs), results


# --- reaching targets -----------------------------------------------------------------------------------------


def test_reaches_random_reachable_targets_from_another_start(setup):
    kin, cc = setup
    rng = np.random.default_rng(30)
    for q_true in regular_configurations(kin, rng, 100):
        target = target_of(kin, q_true)
        start = regular_start(kin, cc, rng, q_true, 0.25)
        r = cc.solve(start, *target, tolerance_m=1e-9, tolerance_rad=1e-9)
        assert r.converged, r
        assert within_limits(kin, r.q)
        e_p, e_r, e_psi = residual(kin, r.q, target)
        assert e_p <= 1e-6 and e_r <= 1e-6 and e_psi <= 1e-6
        assert max(r.position_error_m, r.orientation_error_rad, abs(r.psi_error_rad)) <= 1e-9
        assert r.damping == 0.0 and not r.joint_limited


def test_a_target_already_met_costs_one_iteration_and_moves_nothing(setup):
    kin, cc = setup
    q = regular_configurations(kin, np.random.default_rng(31), 1)[0]
    r = cc.solve(q, *target_of(kin, q))
    assert r.converged and r.iterations == 1
    np.testing.assert_array_equal(r.q, q)


def test_main_slave_reaches_the_table_in_front_with_the_tool_down(main_setup):
    kin, cc = main_setup
    tool_down = np.array([0.0, 0.0, 1.0, 0.0])  # half turn about y: tool z axis pointing down, x backwards
    start = np.array([0.0, 1.0, 0.0, 1.5, 0.0, 0.6, 0.0])
    for x in np.linspace(0.25, 0.6, 8):
        for y in np.linspace(-0.25, 0.25, 5):
            target = (np.array([x, y, 0.0]), tool_down, 0.3)  # on the table surface, elbow swivelled out a little
            r = cc.solve(start, *target, max_iterations=200, tolerance_m=1e-9, tolerance_rad=1e-9)
            assert r.converged, (x, y, r)


# --- repeatability: the same target gives the same q ----------------------------------------------------------


def test_same_target_same_q_from_different_warm_starts(setup):
    kin, cc = setup
    rng = np.random.default_rng(32)
    for q_true in regular_configurations(kin, rng, 20):
        target = target_of(kin, q_true)
        solutions = []
        for _ in range(5):
            start = np.minimum(np.maximum(q_true + rng.uniform(-0.15, 0.15, 7), kin.q_min), kin.q_max)
            r = cc.solve(start, *target, **TIGHT)
            assert r.converged
            solutions.append(r.q)
        for q in solutions:
            np.testing.assert_allclose(q, q_true, atol=1e-9)


def regular_joint_path(kin, cc, rng, q_a, q_b, n, size=0.25):
    """n configurations from q_a to q_b (excluded) along a random detour, every one of them regular."""
    for _ in range(100):
        bump = rng.uniform(-size, size, 7)
        path = [q_a + s * (q_b - q_a) + math.sin(math.pi * s) * bump for s in np.linspace(0.0, 1.0, n)[1:]]
        if all(is_regular(kin, cc, q) and within_limits(kin, q) for q in path[:: max(1, n // 50)]):
            return path
    raise AssertionError("no regular detour found")


def is_regular(kin, cc, q):
    state = kin.evaluate(q)
    sigma = np.linalg.svd(state.jacobian, compute_uv=False)[-1]
    return sigma > 2 * cc.params.singular_value_threshold and state.swivel_distance_m > 2 * kin.singular_distance_m


def track(kin, cc, q, targets):
    """Run `step` once per target (one control cycle each): the final q and the worst per-cycle residual."""
    worst = 0.0
    for target in targets:
        q = cc.step(q, *target).q
        worst = max(worst, max(residual(kin, q, target)))
    return q, worst


def two_iterations(kin, cc):
    """The solver with two Newton iterations per cycle: enough to converge within every cycle."""
    return ConfigurationControl(kin, dataclasses.replace(cc.params, iterations_per_cycle=2))


def test_different_task_space_paths_to_the_same_target_end_at_the_same_q(setup):
    """Targets move ~1 mm and ~5 mrad per cycle along detours in position, orientation and psi alike."""
    kin, cc = setup
    cc = two_iterations(kin, cc)
    rng = np.random.default_rng(33)
    for q_a in regular_configurations(kin, rng, 4, margin=0.5, min_sigma=0.1):
        q_b = q_a + rng.uniform(-0.1, 0.1, 7)
        target_b = target_of(kin, q_b)
        finals = []
        for _ in range(3):
            detour = [target_of(kin, q) for q in regular_joint_path(kin, cc, rng, q_a, q_b, 300)]
            q_end, worst = track(kin, cc, q_a, detour)
            assert worst <= 1e-6  # away from singularities `step` converges every cycle
            finals.append(cc.solve(q_end, *target_b, **TIGHT).q)
        for q in finals:
            np.testing.assert_allclose(q, q_b, atol=1e-9)


def test_a_closed_loop_in_task_space_brings_the_joints_back(setup):
    """Cyclicity, the reason for configuration control rather than pseudoinverse control (Sec. 3.1): the
    loop is driven by its targets only, so any drift of the self-motion would show."""
    kin, cc = setup
    cc2 = two_iterations(kin, cc)
    rng = np.random.default_rng(34)
    for q_a in regular_configurations(kin, rng, 4, margin=0.5, min_sigma=0.1):
        loop = [target_of(kin, q) for q in regular_joint_path(kin, cc, rng, q_a, q_a, 400)]
        q_end, worst = track(kin, cc2, q_a, loop)
        assert worst <= 1e-6
        np.testing.assert_allclose(cc2.solve(q_end, *target_of(kin, q_a), **TIGHT).q, q_a, atol=1e-9)
        # one iteration per cycle (the default) lags by a quadratically small residual, and closes the loop too
        q_end, worst = track(kin, cc, q_a, loop)
        assert worst <= 2e-5
        np.testing.assert_allclose(cc.solve(q_end, *target_of(kin, q_a), **TIGHT).q, q_a, atol=1e-9)


def test_step_spends_at_most_iterations_per_cycle(setup):
    kin, cc = setup
    rng = np.random.default_rng(35)
    q_a, q_b = regular_configurations(kin, rng, 2)
    r = cc.step(q_a, *target_of(kin, q_b))
    assert r.iterations == cc.params.iterations_per_cycle and not r.converged
    assert np.abs(r.q - q_a).max() <= cc.params.iterations_per_cycle * cc.params.max_step_rad * (1 + 1e-12)


# --- limits, steps and singularities --------------------------------------------------------------------------


def test_every_step_is_bounded_and_stays_inside_the_joint_limits(setup):
    kin, cc = setup
    rng = np.random.default_rng(36)
    max_step = cc.params.max_step_rad * (1 + 1e-12)
    limited = 0
    for q_true in regular_configurations(kin, rng, 10):
        j = rng.integers(7)
        q_beyond = q_true.copy()
        q_beyond[j] = kin.q_max[j] + 0.4  # the target's own solution lies beyond a limit
        qs, results = single_iterations(cc, q_true, target_of(kin, q_beyond), 60)
        assert np.isfinite(qs).all()
        assert all(within_limits(kin, q) for q in qs)
        assert np.abs(np.diff(qs, axis=0)).max() <= max_step
        limited += any(r.joint_limited for r in results)
    assert limited >= 5  # most of these runs had to be held at a limit


def test_an_out_of_range_warm_start_is_brought_inside_the_limits(setup):
    kin, cc = setup
    q = regular_configurations(kin, np.random.default_rng(37), 1)[0]
    r = cc.step(kin.q_max + 0.1, *target_of(kin, q))
    assert within_limits(kin, r.q)


def test_an_unreachable_target_settles_finitely_and_damped(setup):
    kin, cc = setup
    rng = np.random.default_rng(38)
    q = regular_configurations(kin, rng, 1)[0]
    p, q_tool, psi = target_of(kin, q)
    s, _, _ = kin.points(q)
    far = s + 1.5 * (p - s) / np.linalg.norm(p - s)  # beyond the reach
    qs, results = single_iterations(cc, q, (far, q_tool, psi), 600)
    assert np.isfinite(qs).all()
    assert all(within_limits(kin, q) for q in qs)
    assert np.abs(np.diff(qs, axis=0)).max() <= cc.params.max_step_rad * (1 + 1e-12)
    assert all(r.damping > 0.0 for r in results)
    assert np.abs(np.diff(qs[-100:], axis=0)).max() < 1e-3  # it settles instead of jumping to and fro
    assert results[-1].position_error_m < results[0].position_error_m


def test_main_slave_converges_next_to_its_stretched_elbow_limit(main_setup):
    kin, cc = main_setup
    q_a = np.array([0.2, 1.0, 0.3, 0.07, 0.4, 0.8, 0.1])
    q_b = q_a + [0.05, 0.0, 0.0, -0.015, 0.0, 0.0, 0.0]  # elbow 0.055 rad: 11 mm from S-W, sigma_min ~ 0.009
    assert kin.evaluate(q_b).swivel_distance_m < kin.singular_distance_m
    r = cc.solve(q_a, *target_of(kin, q_b), max_iterations=2000, tolerance_m=1e-9, tolerance_rad=1e-9)
    assert r.converged
    np.testing.assert_allclose(r.q, q_b, atol=1e-6)


def wrist_on_reference_line(kin, cc, rng, offset_m):
    """A reachable q whose wrist lies offset_m from the reference line through S (found with an auxiliary
    reference vector, normal to the real one, for which this configuration is regular)."""
    v = np.array(kin.reference_vector)
    aux_v = np.cross(v, [1.0, 0.0, 0.0] if abs(v[0]) < 0.9 else [0.0, 1.0, 0.0])
    aux_v /= np.linalg.norm(aux_v)
    aux_kin = SlaveKinematics(kin.robot, SwivelParams(reference_vector=tuple(aux_v), singular_distance_m=0.02))
    aux = ConfigurationControl(aux_kin, cc.params)
    normal = np.cross(v, aux_v)
    for q in regular_configurations(kin, rng, 200, margin=0.3):
        p, q_tool, psi_aux = aux_kin.forward(q)
        s, _, w = kin.points(q)
        R = quat.to_matrix(q_tool)
        w_in_tool = R.T @ (w - p)  # the wrist centre is fixed in the tool frame
        w_star = s + np.linalg.norm(w - s) * v + offset_m * normal
        r = aux.solve(q, w_star - R @ w_in_tool, q_tool, psi_aux, max_iterations=100, **TIGHT)
        if r.converged and not r.joint_limited:
            return r.q
    raise AssertionError("no configuration with the wrist on the reference line found")


@pytest.mark.parametrize("offset_m", [0.0, 1e-4])
def test_wrist_on_the_reference_line_is_finite_bounded_and_damped(setup, offset_m):
    kin, cc = setup
    rng = np.random.default_rng(39)
    q_sing = wrist_on_reference_line(kin, cc, rng, offset_m)
    state = kin.evaluate(q_sing)
    assert state.wrist_offset_m == pytest.approx(offset_m, abs=1e-9)
    assert np.isfinite(state.jacobian).all()
    p, q_tool, psi = target_of(kin, q_sing)
    start = q_sing + rng.uniform(-0.05, 0.05, 7)
    qs, results = single_iterations(cc, start, (p, q_tool, psi + 1.0), 300)  # psi asked to swivel by 1 rad
    assert np.isfinite(qs).all()
    assert all(within_limits(kin, q) for q in qs)
    assert np.abs(np.diff(qs, axis=0)).max() <= cc.params.max_step_rad * (1 + 1e-12)
    assert any(r.damping >= cc.params.damping_max for r in results)
    first, last = results[0], results[-1]
    if offset_m == 0.0:  # the pose, well defined, is still reached; psi, undefined here, is released
        assert last.position_error_m < 1e-6 and last.orientation_error_rad < 1e-6
    else:  # psi is defined but steep: the damped iteration makes its way, slowly
        assert last.position_error_m < first.position_error_m and abs(last.psi_error_rad) < abs(first.psi_error_rad)


def test_newton_step_at_an_exactly_singular_jacobian_is_finite_and_fully_damped(setup):
    kin, cc = setup
    q = regular_configurations(kin, np.random.default_rng(40), 1)[0]
    jac = kin.evaluate(q).jacobian
    jac[6] = 0.0  # psi's gradient at a swivel singularity
    jac[:, 2] = jac[:, 0]  # and two joints that do the same thing
    error = np.array([0.01, -0.02, 0.005, 0.1, 0.0, -0.05, 0.7])
    dq, lam = cc.newton_step(jac.copy(), error, 0.0)
    assert np.isfinite(dq).all()
    e_released = np.append(error[:6], 0.0)  # psi's error is released with its row
    assert lam == pytest.approx(math.hypot(cc.params.damping_max, np.linalg.norm(e_released)))
    assert np.linalg.norm(dq) <= np.linalg.norm(e_released) / (2 * lam) * (1 + 1e-9)  # the DLS bound
    undamped = ConfigurationControl(kin, dataclasses.replace(cc.params, damping_max=0.0))
    dq, _ = undamped.newton_step(jac.copy(), error, 0.0)
    assert np.isfinite(dq).all()


@pytest.mark.parametrize(
    "target",
    [
        (np.array([np.nan, 0.0, 0.5]), np.array([1.0, 0.0, 0.0, 0.0]), 0.0),
        (np.array([0.3, 0.0, 0.5]), np.array([0.0, 0.0, 0.0, 0.0]), 0.0),
        (np.array([0.3, 0.0, 0.5]), np.array([1.0, 0.0, 0.0, 0.0]), math.inf),
    ],
)
def test_a_non_finite_target_is_refused(main_setup, target):
    kin, cc = main_setup
    with pytest.raises(UnsafeCommand, match="target"):
        cc.step(np.full(7, 0.3), *target)


def test_a_non_unit_target_quaternion_means_its_direction(setup):
    kin, cc = setup
    rng = np.random.default_rng(41)
    q_true = regular_configurations(kin, rng, 1)[0]
    p, q_tool, psi = target_of(kin, q_true)
    r = cc.solve(q_true + 0.1, p, 3.0 * q_tool, psi, **TIGHT)
    np.testing.assert_allclose(r.q, q_true, atol=1e-9)
