"""Contact models at the slave's tool tip: they never pull, push k * depth along the right normal, are stable at
the plant's 10 kHz, and the screw turns, advances and bottoms out as specified."""

import math

import numpy as np
import pytest

from teleop.errors import ConfigError
from teleop.sim_hw.environment_composite import Composite
from teleop.schema import build
from teleop.sim_hw.environment import (
    Cone,
    ConeParams,
    EnvironmentConfig,
    FreeSpace,
    Screw,
    ScrewParams,
    Sponge,
    SpongeParams,
    environment_from_config,
    make_environment,
)

DT = 1e-4
R_DOWN = np.diag([1.0, -1.0, -1.0])  # tool z pointing down
ZERO = np.zeros(3)


def rot_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def cone_surface_point(cone: Cone, azimuth, along, inward=False):
    """A point on the lateral surface `along` [m] down the generatrix from the apex, and its outward normal
    (inward with inward=True)."""
    a = cone.params.half_angle_rad
    er = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
    point = np.array(cone.params.apex_m) + along * (math.sin(a) * er - math.cos(a) * np.array([0, 0, 1.0]))
    normal = math.cos(a) * er + math.sin(a) * np.array([0, 0, 1.0])
    return point, -normal if inward else normal


def reference_hit(env, p):
    """(depth [m], outward unit normal (3,)) of the face that pushes a tip at p out of the sponge's block or the
    cone, or None outside: the geometry of the models' docstrings, written out independently of their code."""
    x, y, z = p
    if isinstance(env, Sponge):
        (cx, cy, top), (sx, sy, sz) = env.params.top_center_m, env.params.size_m
        faces = [(top - z, (0.0, 0.0, 1.0)),
                 (sx / 2 - (x - cx), (1.0, 0.0, 0.0)), (sx / 2 + (x - cx), (-1.0, 0.0, 0.0)),
                 (sy / 2 - (y - cy), (0.0, 1.0, 0.0)), (sy / 2 + (y - cy), (0.0, -1.0, 0.0))]
        if min(d for d, _ in faces) <= 0.0 or z <= top - sz:
            return None
        depth, normal = min(faces, key=lambda face: face[0])
        return depth, np.array(normal)
    a, (ax, ay, az) = env.params.half_angle_rad, env.params.apex_m
    r, z_rel = math.hypot(x - ax, y - ay), z - az
    signed = r * math.cos(a) + z_rel * math.sin(a)
    if signed >= 0.0 or not -env.params.height_m < z_rel < 0.0:
        return None
    azimuth = math.atan2(y - ay, x - ax)
    return -signed, np.array([math.cos(a) * math.cos(azimuth), math.cos(a) * math.sin(azimuth), math.sin(a)])


# --- contact never pulls -------------------------------------------------------------------------------------

PULL_CASES = {  # a model and the box [m] around its reference point where tips are drawn
    "sponge KV": (lambda: Sponge(), (0.12, 0.12, 0.12)),
    "sponge HC": (lambda: Sponge(SpongeParams(damping_n_s_per_m=0.0, hunt_crossley_damping_n_s_per_m2=5e4)),
                  (0.12, 0.12, 0.12)),
    "sponge friction": (lambda: Sponge(SpongeParams(friction_coefficient=0.8)), (0.12, 0.12, 0.12)),
    "cone KV": (lambda: Cone(), (0.06, 0.06, 0.11)),
    "cone HC": (lambda: Cone(ConeParams(hunt_crossley_damping_n_s_per_m2=1e6)), (0.06, 0.06, 0.11)),
    "cone friction": (lambda: Cone(ConeParams(friction_coefficient=0.5)), (0.06, 0.06, 0.11)),
}


@pytest.mark.parametrize("case", PULL_CASES)
def test_contact_never_pulls_even_when_leaving_fast(case):
    make, (bx, by, bz) = PULL_CASES[case]
    env = make()
    rng = np.random.default_rng(sum(map(ord, case)))
    centre = np.array(env.params.top_center_m if isinstance(env, Sponge) else env.params.apex_m)
    touched = 0
    for _ in range(3000):
        p = centre + rng.uniform([-bx, -by, -bz], [bx, by, 0.01])
        v = rng.normal(0.0, 1.0, 3) * rng.choice([0.01, 0.3, 10.0])  # up to 10 m/s in any direction
        f = env.wrench_on_tool(p, R_DOWN, v, ZERO, DT)
        hit = reference_hit(env, p)
        assert env.in_contact == (hit is not None)
        if hit is None:
            np.testing.assert_array_equal(f, 0.0)
            continue
        touched += 1
        _, n = hit
        assert f[:3] @ n >= 0.0
        np.testing.assert_array_equal(f[3:], 0.0)  # a point contact: no moment about the tip
    assert touched > 300


def test_screw_contacts_never_pull_axially():
    env = Screw()
    rng = np.random.default_rng(5)
    axis = np.array([*env.params.axis_xy_m, env.params.head_top_z0_m])
    for _ in range(5000):
        p = axis + rng.uniform([-0.008, -0.008, -0.03], [0.008, 0.008, 0.002])
        v = rng.normal(0.0, 1.0, 3) * rng.choice([0.01, 0.3, 10.0])
        f = env.wrench_on_tool(p, R_DOWN, v, ZERO, DT)
        assert f[2] >= 0.0
        r = math.hypot(p[0] - axis[0], p[1] - axis[1])
        if r >= env.params.head_radius_m:  # beside the head only the plate touches: straight up
            assert f[0] == f[1] == 0.0


# --- static forces ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("depth", [1e-4, 0.003, 0.02])
def test_sponge_pushes_k_depth_up_through_its_top(depth):
    env = Sponge()
    cx, cy, top = env.params.top_center_m
    f = env.wrench_on_tool(np.array([cx + 0.03, cy - 0.05, top - depth]), R_DOWN, ZERO, ZERO, DT)
    np.testing.assert_allclose(f, [0, 0, 500.0 * depth, 0, 0, 0], atol=1e-12)
    assert env.in_contact


@pytest.mark.parametrize("axis,sign", [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)])
def test_sponge_pushes_k_depth_out_through_the_nearest_side(axis, sign):
    env = Sponge(SpongeParams(stiffness_n_per_m=800.0))
    p = np.array(env.params.top_center_m)
    depth = 0.004
    p[axis] += sign * (0.5 * env.params.size_m[axis] - depth)
    p[2] -= 0.03  # deeper below the top than inside the side
    f = env.wrench_on_tool(p, R_DOWN, ZERO, ZERO, DT)
    expected = np.zeros(6)
    expected[axis] = sign * 800.0 * depth
    np.testing.assert_allclose(f, expected, atol=1e-12)


def test_sponge_is_free_outside_the_block():
    env = Sponge()
    cx, cy, top = env.params.top_center_m
    outside = ([cx, cy, top + 1e-6], [cx + 0.1001, cy, top - 0.01], [cx, cy - 0.1001, top - 0.01],
               [cx, cy, top - 0.1001])
    for p in outside:
        np.testing.assert_array_equal(env.wrench_on_tool(np.array(p), R_DOWN, ZERO, ZERO, DT), 0.0)
        assert not env.in_contact


def test_cone_pushes_k_depth_along_the_surface_normal():
    env = Cone()
    rng = np.random.default_rng(3)
    a = env.params.half_angle_rad
    for _ in range(200):
        azimuth, along, depth = rng.uniform(0, 2 * math.pi), rng.uniform(0.01, 0.09), rng.uniform(1e-5, 2e-3)
        surface, n = cone_surface_point(env, azimuth, along)
        generatrix = np.array([math.sin(a) * math.cos(azimuth), math.sin(a) * math.sin(azimuth), -math.cos(a)])
        assert abs(n @ generatrix) < 1e-12 and abs(np.linalg.norm(n) - 1) < 1e-12
        f = env.wrench_on_tool(surface - depth * n, R_DOWN, ZERO, ZERO, DT)
        np.testing.assert_allclose(f[:3], 5.0e4 * depth * n, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(f[3:], 0.0)


def test_cone_is_free_outside_its_surface_and_below_its_base():
    env = Cone()
    surface, n = cone_surface_point(env, 0.7, 0.05)
    for p in (surface + 1e-6 * n, np.array(env.params.apex_m) + [0, 0, 1e-6],
              np.array(env.params.apex_m) - [0, 0, env.params.height_m + 1e-6]):
        np.testing.assert_array_equal(env.wrench_on_tool(p, R_DOWN, ZERO, ZERO, DT), 0.0)


def test_damping_adds_along_the_normal_going_in():
    env = Cone()
    surface, n = cone_surface_point(env, 0.0, 0.05)
    p = surface - 1e-3 * n
    f_static = env.wrench_on_tool(p, R_DOWN, ZERO, ZERO, DT)
    f_going_in = env.wrench_on_tool(p, R_DOWN, -0.1 * n, ZERO, DT)
    np.testing.assert_allclose(f_going_in[:3] - f_static[:3], 30.0 * 0.1 * n, atol=1e-9)


def test_friction_sticks_below_mu_fn_and_slides_at_mu_fn_against_the_motion():
    params = SpongeParams(
        friction_coefficient=0.5, tangential_stiffness_n_per_m=2000.0, tangential_damping_n_s_per_m=0.0
    )
    env = Sponge(params)
    cx, cy, top = params.top_center_m
    depth = 0.01
    fn = 500.0 * depth
    touch = np.array([cx, cy, top - depth])
    np.testing.assert_allclose(env.wrench_on_tool(touch, R_DOWN, ZERO, ZERO, DT), [0, 0, fn, 0, 0, 0])
    small = 0.5 * 0.5 * fn / 2000.0  # half the stretch at which the anchor slides
    f = env.wrench_on_tool(touch + [small, 0, 0], R_DOWN, ZERO, ZERO, DT)
    np.testing.assert_allclose(f, [-2000.0 * small, 0, fn, 0, 0, 0], atol=1e-12)  # stuck: the spring holds
    direction = np.array([0.6, 0.8, 0.0])
    for i in range(1, 101):  # slide 5 cm diagonally
        f = env.wrench_on_tool(touch + i * 5e-4 * direction, R_DOWN, 0.1 * direction, ZERO, DT)
    np.testing.assert_allclose(f, [-0.5 * fn * 0.6, -0.5 * fn * 0.8, fn, 0, 0, 0], atol=1e-12)
    back = touch + 100 * 5e-4 * direction
    np.testing.assert_allclose(env.wrench_on_tool(back, R_DOWN, ZERO, ZERO, DT)[:2], [-0.5 * fn * 0.6, -0.5 * fn * 0.8])
    env.wrench_on_tool(back + [0, 0, 0.02], R_DOWN, ZERO, ZERO, DT)  # lift off: the anchor is released
    np.testing.assert_allclose(env.wrench_on_tool(back, R_DOWN, ZERO, ZERO, DT), [0, 0, fn, 0, 0, 0])


# --- stiff contact at the plant's rate ---------------------------------------------------------------------

STIFF_WALLS = {
    "sponge top": (lambda: Sponge(SpongeParams(stiffness_n_per_m=1e5, damping_n_s_per_m=30.0)),
                   lambda env: (np.array(env.params.top_center_m), np.array([0, 0, -1.0]))),
    # a frictionless point pushed onto a convex surface slides off it (rightly): friction holds it here
    "cone side": (lambda: Cone(ConeParams(stiffness_n_per_m=1e5, friction_coefficient=0.3,
                                          tangential_stiffness_n_per_m=1e5)),
                  lambda env: cone_surface_point(env, 1.0, 0.05, inward=True)),
    "screw head": (lambda: Screw(ScrewParams(axial_stiffness_n_per_m=1e5)),
                   lambda env: (np.array([env.params.axis_xy_m[0], env.params.axis_xy_m[1] + 0.004,
                                          env.params.head_top_z0_m]), np.array([0, 0, -1.0]))),
}


@pytest.mark.parametrize("mass", [1.0, 5.0])
@pytest.mark.parametrize("wall", STIFF_WALLS)
def test_point_mass_pushed_into_a_1e5_wall_settles_at_10_khz(wall, mass):
    make, surface = STIFF_WALLS[wall]
    env = make()
    p0, inward = surface(env)
    push, k, c_air = 20.0, 1e5, 2.0
    p, v = p0.copy(), 0.1 * inward  # arrives at 0.1 m/s, bounces, then is held by the push
    depth = np.empty(25000)
    for i in range(depth.size):  # semi-implicit Euler: v first, then p with the new v
        f = env.wrench_on_tool(p, R_DOWN, v, ZERO, DT)[:3]
        v = v + DT * (f + push * inward - c_air * v) / mass
        p = p + DT * v
        depth[i] = (p - p0) @ inward
    first, last = np.ptp(depth[:2000]), np.ptp(depth[-2000:])
    assert np.all(np.isfinite(depth)) and depth.max() < 0.01
    assert last < 0.02 * first  # the oscillation dies out
    assert abs(depth[-2000:].mean() - push / k) < 0.02 * push / k  # resting where k * depth = push


# --- the screw ----------------------------------------------------------------------------------------------


def pressed_in_slot(env: Screw, press=1e-4, offset=(0.0, 0.0)):
    """A tip on the axis (plus offset), in the slot, pressing `press` [m] into its bottom."""
    x, y = env.params.axis_xy_m
    return np.array([x + offset[0], y + offset[1], env.head_top_z - env.params.slot_depth_m - press])


def turn(env: Screw, total_angle, step=0.01, R0=R_DOWN):
    """Rotate the pressed-in tool about world z by total_angle [rad] (negative = tightening); last wrench."""
    n = max(1, math.ceil(abs(total_angle) / step))
    rate = total_angle / (n * DT)
    f = None
    for i in range(1, n + 1):
        f = env.wrench_on_tool(pressed_in_slot(env), rot_z(total_angle * i / n) @ R0, ZERO, np.array([0, 0, rate]), DT)
    return f


def test_screw_advances_one_pitch_per_turn_against_the_thread_torque():
    params = ScrewParams()
    env = Screw(params)
    env.wrench_on_tool(pressed_in_slot(env), R_DOWN, ZERO, ZERO, DT)
    assert env.engaged and env.turns == 0.0
    lag = params.thread_torque_nm / params.torsional_stiffness_nm_per_rad  # spring deflection while slipping
    f = turn(env, -3 * 2 * math.pi)
    assert env.turns == pytest.approx(3.0 - lag / (2 * math.pi), abs=1e-9)
    assert env.head_top_z == pytest.approx(params.head_top_z0_m - params.pitch_m * env.turns, abs=1e-15)
    assert f[5] == pytest.approx(params.thread_torque_nm)  # the thread resists tightening (about -z)
    assert f[2] > 0.0  # still pressing on the slot bottom, which went down with the screw
    # loosening turns it back the same way
    before = env.turns
    turn(env, 2 * math.pi, R0=rot_z(-3 * 2 * math.pi) @ R_DOWN)
    assert env.turns == pytest.approx(before - 1.0 + 2 * lag / (2 * math.pi), abs=1e-9)


def test_screw_does_not_turn_below_the_thread_torque():
    params = ScrewParams()
    env = Screw(params)
    angle = 0.8 * params.thread_torque_nm / params.torsional_stiffness_nm_per_rad
    env.wrench_on_tool(pressed_in_slot(env), R_DOWN, ZERO, ZERO, DT)
    for sign in (-1.0, 1.0):
        f = env.wrench_on_tool(pressed_in_slot(env), rot_z(sign * angle) @ R_DOWN, ZERO, ZERO, DT)
        assert env.turns == 0.0
        assert f[5] == pytest.approx(-sign * params.torsional_stiffness_nm_per_rad * angle)  # the spring, stuck


def test_screw_bottoms_out_at_its_configured_turns():
    params = ScrewParams(max_turns=2.0, initial_turns=0.5)
    env = Screw(params)
    env.wrench_on_tool(pressed_in_slot(env), R_DOWN, ZERO, ZERO, DT)
    turn(env, -3 * 2 * math.pi)
    f = env.wrench_on_tool(pressed_in_slot(env), rot_z(-3 * 2 * math.pi) @ R_DOWN, ZERO, ZERO, DT)  # at rest
    assert env.turns == 2.0
    assert env.head_top_z == pytest.approx(params.head_top_z0_m - 2.0 * params.pitch_m)
    assert env.head_top_z - params.head_height_m == pytest.approx(env.plate_z)  # the head sits on the plate
    excess = 3 * 2 * math.pi - 1.5 * 2 * math.pi
    assert f[5] == pytest.approx(params.torsional_stiffness_nm_per_rad * excess, rel=1e-6)  # the rotational stop


def test_socket_wall_pushes_the_tip_toward_the_axis_only_beyond_its_clearance():
    params = ScrewParams()
    env = Screw(params)
    k = params.lateral_stiffness_n_per_m
    offset = np.array([1e-3, -0.6e-3])
    rho = np.linalg.norm(offset)
    inserted = pressed_in_slot(env, press=-1e-4, offset=offset)  # below the chamfer, not touching the bottom
    f = env.wrench_on_tool(inserted, R_DOWN, ZERO, ZERO, DT)
    expected = -k * (rho - params.clearance_m) * offset / rho
    np.testing.assert_allclose(f[:3], [expected[0], expected[1], 0.0], rtol=1e-12)
    assert env.in_contact and env.engaged
    # within the clearance the tool is free laterally
    centred = pressed_in_slot(env, press=-1e-4, offset=np.array([0.5 * params.clearance_m, 0.0]))
    np.testing.assert_array_equal(env.wrench_on_tool(centred, R_DOWN, ZERO, ZERO, DT)[:2], 0.0)
    # half way down the chamfer the wall is still wider than the offset: entering at the rim has no force step
    half_lead_in = inserted.copy()
    half_lead_in[2] = env.head_top_z - 0.5 * params.lead_in_m
    wall = params.slot_radius_m - 0.5 * (params.slot_radius_m - params.clearance_m)
    assert rho < wall
    np.testing.assert_array_equal(env.wrench_on_tool(half_lead_in, R_DOWN, ZERO, ZERO, DT)[:2], 0.0)
    above = inserted.copy()
    above[2] = env.head_top_z + 1e-5
    np.testing.assert_array_equal(env.wrench_on_tool(above, R_DOWN, ZERO, ZERO, DT), 0.0)
    assert not env.in_contact and not env.engaged
    # on the head beside the slot: only the head's top pushes, straight up
    beside = np.array([params.axis_xy_m[0] + 0.004, params.axis_xy_m[1], env.head_top_z - 1e-4])
    np.testing.assert_allclose(env.wrench_on_tool(beside, R_DOWN, ZERO, ZERO, DT), [0, 0, 5.0, 0, 0, 0])


def test_reinsertion_takes_the_tool_orientation_afresh():
    env = Screw()
    env.wrench_on_tool(pressed_in_slot(env), R_DOWN, ZERO, ZERO, DT)
    turn(env, -1.0)
    turns = env.turns
    lifted = pressed_in_slot(env, press=-0.01)
    env.wrench_on_tool(lifted, rot_z(-1.0) @ R_DOWN, ZERO, ZERO, DT)
    assert not env.engaged
    f = env.wrench_on_tool(pressed_in_slot(env), rot_z(2.0) @ R_DOWN, ZERO, ZERO, DT)  # regrip elsewhere
    assert env.engaged and f[5] == 0.0 and env.turns == turns


def test_screw_geometry_is_checked():
    with pytest.raises(ValueError, match="slot_radius_m"):
        ScrewParams(slot_radius_m=0.006)
    with pytest.raises(ConfigError, match="screw.lead_in_m"):
        build(EnvironmentConfig, {"kind": "screw", "screw": {"lead_in_m": 0.003}}, "scenario.toml")


# --- the factory ----------------------------------------------------------------------------------------------


def test_factory_makes_each_model_by_name():
    assert isinstance(make_environment("free"), FreeSpace)
    assert isinstance(make_environment("sponge"), Sponge)
    assert isinstance(make_environment("cone", ConeParams(stiffness_n_per_m=1e4)), Cone)
    assert isinstance(make_environment("screw"), Screw)
    with pytest.raises(ConfigError, match="'free', 'sponge', 'cone', 'screw'"):
        make_environment("wall")
    with pytest.raises(ConfigError, match="ConeParams"):
        make_environment("cone", SpongeParams())


def test_environment_config_from_a_toml_table():
    cfg = build(EnvironmentConfig, {"kind": "cone", "cone": {"stiffness_n_per_m": 8e4}}, "scenario.toml")
    env = environment_from_config(cfg)
    assert isinstance(env, Cone) and env.params.stiffness_n_per_m == 8e4
    assert isinstance(environment_from_config(EnvironmentConfig()), FreeSpace)
    with pytest.raises(ConfigError, match="kind"):
        build(EnvironmentConfig, {"kind": "jelly"}, "scenario.toml")


def test_free_space_never_touches():
    env = FreeSpace()
    np.testing.assert_array_equal(env.wrench_on_tool(np.zeros(3), np.eye(3), np.ones(3), np.ones(3), DT), 0.0)
    assert not env.in_contact


# --- the broad phase: clearance and prepare_step -------------------------------------------------------------

def composite_scene():
    from teleop.sim_hw.environment_composite import Composite

    return Composite([Sponge(SpongeParams(top_center_m=(0.5, 0.0, 0.4))),
                      Cone(ConeParams(apex_m=(0.8, 0.0, 0.42), friction_coefficient=0.5))])


CLEARANCE_CASES = {  # a model and the centre and half-size [m] of the box where tips are drawn
    "sponge": (lambda: Sponge(), (0.63, 0.0, 0.40), (0.16, 0.16, 0.10)),
    "cone": (lambda: Cone(), (0.63, 0.0, 0.40), (0.08, 0.08, 0.08)),
    "screw": (lambda: Screw(ScrewParams(initial_turns=1.0)), (0.63, 0.0, 0.436), (0.009, 0.009, 0.009)),
    "sponge and cone": (composite_scene, (0.65, 0.0, 0.38), (0.25, 0.12, 0.08)),
}


@pytest.mark.parametrize("case", CLEARANCE_CASES)
def test_no_tip_closer_than_the_clearance_touches(case):
    """clearance_m(p) is a lower bound of the distance to contact: every tip within it of p is free, and
    tips are found in contact at a distance just beyond it (the bound is not vacuous)."""
    make, centre, half = CLEARANCE_CASES[case]
    env = make()
    rng = np.random.default_rng(3)
    tight = 0
    for _ in range(4000):
        p = np.array(centre) + rng.uniform(-1.0, 1.0, 3) * np.array(half)
        c = env.clearance_m(p)
        assert c >= 0.0
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        q = p + 0.999 * c * rng.uniform() ** (1 / 3) * direction
        env.reset()
        env.wrench_on_tool(q, R_DOWN, ZERO, ZERO, DT)
        assert not (c > 0.0 and env.in_contact), (p, c, q)
        env.reset()
        env.wrench_on_tool(p, R_DOWN, ZERO, ZERO, DT)
        if env.in_contact:
            assert c == 0.0
            tight += 1
    assert tight > 100  # the draw box reaches into the bodies


@pytest.mark.parametrize("case", CLEARANCE_CASES)
def test_a_skipped_step_leaves_the_model_as_a_call_outside_does(case):
    make, centre, _ = CLEARANCE_CASES[case]
    far = np.array(centre) + np.array([0.0, 0.0, 0.5])
    env = make()
    assert env.prepare_step(far, 0.01) is False
    assert not env.in_contact
    assert env.prepare_step(far, 1.0) is True  # within reach: evaluated


def test_skipping_a_step_releases_friction_and_the_screw_coupling_like_leaving_does():
    cone = Cone(ConeParams(friction_coefficient=0.5))
    inside, _ = cone_surface_point(cone, 0.3, 0.03, inward=True)
    point = inside - 1e-4 * cone_surface_point(cone, 0.3, 0.03)[1]
    cone.wrench_on_tool(point, R_DOWN, ZERO, ZERO, DT)
    assert cone.in_contact and cone.friction_anchor is not None
    assert cone.prepare_step(point + np.array([0.0, 0.0, 0.3]), 0.01) is False
    assert not cone.in_contact and cone.friction_anchor is None

    screw = Screw()
    screw.wrench_on_tool(pressed_in_slot(screw), R_DOWN, ZERO, ZERO, DT)
    assert screw.in_contact and screw.engaged
    assert screw.prepare_step(pressed_in_slot(screw) + np.array([0.0, 0.0, 0.1]), 0.01) is False
    assert not screw.in_contact and not screw.engaged


class CountingPart:
    """A part far from everything that counts the times its wrench is asked for."""

    in_contact = False
    calls = 0

    def clearance_m(self, p):
        return 10.0

    def prepare_step(self, p, reach_m):
        return reach_m >= 10.0

    def leave(self):
        pass

    def wrench_on_tool(self, p, R, v, w, dt):
        self.calls += 1
        return np.zeros(6)


def test_a_composite_evaluates_only_the_parts_within_reach():
    scene = composite_scene()
    sponge, cone = scene.parts
    counted = CountingPart()
    spied = Composite([*scene.parts, counted])
    over_sponge = np.array([0.5, 0.0, 0.41])
    assert spied.prepare_step(over_sponge, 0.02) is True
    spied.wrench_on_tool(over_sponge, R_DOWN, ZERO, ZERO, DT)
    assert counted.calls == 0  # out of reach this step: never asked
    assert spied.prepare_step(over_sponge, 20.0) is True
    spied.wrench_on_tool(over_sponge, R_DOWN, ZERO, ZERO, DT)
    assert counted.calls == 1  # within reach: asked
    assert scene.prepare_step(over_sponge, 0.02) is True
    inside = np.array([0.5, 0.0, 0.39])
    f = scene.wrench_on_tool(inside, R_DOWN, ZERO, ZERO, DT)
    np.testing.assert_allclose(f[:3], [0.0, 0.0, 500.0 * 0.01])
    assert scene.in_contact
    assert scene.prepare_step(np.array([0.5, 0.0, 0.9]), 0.02) is False
    assert not scene.in_contact and not sponge.in_contact
