"""The compiled contact sub-step (teleop/sim_hw/_substep.c, contact_models.c): one call is the composition it
documents, the plant's fused path gives the motion a Python call of the same environment gives, and arrays of the
wrong kind are refused before anything is written."""

import math

import numpy as np
import pytest

from teleop.sim_hw import _substep
from teleop.sim_hw.environment import Cone, ConeParams, Screw, ScrewParams, Sponge, SpongeParams
from teleop.sim_hw.environment_composite import Composite
from teleop.sim_hw.robot_plant import RobotPlant

R_DOWN = np.diag([1.0, -1.0, -1.0])


def rot_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def touching_models():
    """A composite of a sponge and a cone side by side with a tip pressed into both at once (they overlap)."""
    sponge = Sponge(SpongeParams(top_center_m=(0.6, 0.0, 0.4), friction_coefficient=0.5))
    cone = Cone(ConeParams(apex_m=(0.6, 0.0, 0.42), friction_coefficient=0.3))
    return Composite([sponge, cone]), np.array([0.601, 0.002, 0.395])


@pytest.mark.parametrize("order", ["C", "F"])
def test_contact_substep_is_twist_then_wrench_then_jt_wrench_then_the_log(order):
    rng = np.random.default_rng(5)
    scene, p = touching_models()
    twin, _ = touching_models()
    n = 7
    jac = np.asarray(rng.normal(size=(6, n)) * 0.3, order=order)
    dq, tau = rng.normal(size=n), rng.normal(size=n)
    R = np.asarray(rot_z(0.3) @ R_DOWN, order=order)
    twist, wrench, R_log = np.full(6, np.nan), np.full(6, np.nan), np.full((3, 3), np.nan)
    for step in range(3):  # the friction anchors are set at the first call and pull from the second on
        tau_before = tau.copy()
        expected_twist = jac @ dq
        expected_wrench = twin.wrench_on_tool(p, R, expected_twist[:3], expected_twist[3:], 1e-4)
        touching = _substep.contact_substep(scene.contact_models(), jac, dq, twist, p, R, tau, wrench, R_log)
        assert touching is True and scene.in_contact and all(part.in_contact for part in scene.parts)
        np.testing.assert_allclose(twist, expected_twist, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(wrench, expected_wrench, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(tau, tau_before + jac.T @ wrench, rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(R_log, R)
        p = p + np.array([2e-4, 0.0, 0.0])  # sliding along the surfaces
    assert np.linalg.norm(wrench[:3]) > 1.0  # both models push


def test_the_summed_wrench_is_that_of_the_parts_in_contact():
    scene, p = touching_models()
    sponge, cone = touching_models()[0].parts
    v = np.array([0.01, -0.02, -0.05])
    total = scene.wrench_on_tool(p, R_DOWN, v, np.zeros(3), 1e-4)
    w = np.zeros(3)
    parts = sponge.wrench_on_tool(p, R_DOWN, v, w, 1e-4) + cone.wrench_on_tool(p, R_DOWN, v, w, 1e-4)
    np.testing.assert_allclose(total, parts, rtol=1e-15)
    out = np.full(6, np.nan)
    far = p + [0.0, 0.0, 1.0]
    assert _substep.environment_wrench(scene.contact_models(), far, R_DOWN, v, w, out) is False
    np.testing.assert_array_equal(out, 0.0)  # nothing in reach: zero, and every part out of contact
    assert not scene.in_contact and sponge.friction_anchor is not None and scene.parts[0].friction_anchor is None


@pytest.fixture
def plant_pair(load_robot, free_plant_params):
    """Two identical slave plants at the home pose (no friction, no end stops)."""
    robot, q0 = load_robot("srs7")
    return [RobotPlant(robot, q0, wrench_frame="tool", params=free_plant_params) for _ in range(2)]


def placed(kind, p_tool):
    """A model placed so that the tool tip at p_tool starts 0.5-2 mm inside it."""
    x, y, z = p_tool.tolist()
    if kind == "sponge":
        return Sponge(SpongeParams(top_center_m=(x, y, z + 0.002)))
    if kind == "cone":
        return Cone(ConeParams(apex_m=(x - 0.003, y, z + 0.004)))
    return Screw(ScrewParams(axis_xy_m=(x + 0.0003, y), head_top_z0_m=z + 0.0025))  # pressed into the slot


@pytest.mark.parametrize("kind", ["sponge", "cone", "screw"])
def test_the_fused_plant_path_moves_the_robot_as_a_python_call_of_the_same_model_does(kind, plant_pair):
    fused, called = plant_pair
    q0 = fused.q
    env_fused, env_called = placed(kind, fused.frame_motion()[0]), placed(kind, fused.frame_motion()[0])
    command = np.full(7, 0.2)
    for _ in range(30):
        fused.step(command, 10, 1e-4, external=env_fused, log_external=True)
        called.step(command, 10, 1e-4, external=env_called.wrench_on_tool, log_external=True)
        assert env_fused.in_contact == env_called.in_contact
    assert np.abs(fused.q - q0).max() > 1e-4  # it moved
    np.testing.assert_allclose(fused.q, called.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fused.external_log[0], called.external_log[0], rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(fused.external_log[1], called.external_log[1])
    assert np.abs(called.external_log[0]).max() > 0.1  # the contact acted


def test_a_composite_with_a_python_part_is_called_through_python(plant_pair):
    """A part without compiled models makes the whole composite go through Python: the plant then calls the
    composite every sub-step, the Python part's wrench acts on the arm, and the motion is the one of calling the
    same scene by hand."""
    class Wall:  # pushes the tool up with 20 N whenever asked; counts the calls
        in_contact = False
        calls = 0

        def prepare_step(self, p, reach_m):
            return True

        def contact_models(self):
            return None

        def clearance_m(self, p):
            return 0.0

        def leave(self):
            self.in_contact = False

        def wrench_on_tool(self, p, R, v, w, dt):
            self.calls += 1
            self.in_contact = True
            return np.array([0.0, 0.0, 20.0, 0.0, 0.0, 0.0])

    via_scene, by_hand = plant_pair
    far_sponge = Sponge(SpongeParams(top_center_m=(5.0, 5.0, 5.0)))  # compiled, never touched
    wall = Wall()
    scene = Composite([far_sponge, wall])
    assert scene.contact_models() is None  # the compiled path is not offered
    assert Composite([Sponge(), Cone()]).contact_models() is not None
    command = np.zeros(7)
    q0 = via_scene.q.copy()
    for _ in range(20):
        assert scene.prepare_step(via_scene.frame_motion()[0], 0.01)
        via_scene.step(command, 10, 1e-4, external=scene, log_external=True)
        by_hand.step(command, 10, 1e-4, external=lambda p, R, v, w, dt: np.array([0.0, 0.0, 20.0, 0, 0, 0]),
                     log_external=True)
    assert wall.calls == 20 * 10 and scene.in_contact and not far_sponge.in_contact
    np.testing.assert_allclose(via_scene.external_log[0][:, 2], 20.0)  # the wall's wrench, every sub-step
    assert np.abs(via_scene.q - q0).max() > 1e-5  # the wall moved the arm
    np.testing.assert_array_equal(via_scene.q, by_hand.q)


@pytest.mark.parametrize("bad, match", [
    (lambda a: dict(models=(np.zeros(5),)), "unknown kind code or wrong length"),
    (lambda a: dict(models=(a["models"][0][:-1].copy(),)), "wrong length"),
    (lambda a: dict(models=[a["models"][0]]), "must be a tuple"),
    (lambda a: dict(models=(a["models"][0].astype(np.float32),)), "float64"),
    (lambda a: dict(jacobian=np.zeros((6, 6))), r"jacobian must be a float64 array of shape \(6, 7\)"),
    (lambda a: dict(tau=np.zeros(8)), "tau must have 7 elements"),
    (lambda a: dict(R=np.zeros((3, 2))), r"R must be a float64 array of shape \(3, 3\)"),
    (lambda a: dict(R_log=np.zeros((3, 3))[:, ::-1]), "R_log must be a C-contiguous"),
    (lambda a: dict(twist=np.zeros(5)), "twist must have 6 elements"),
])
def test_wrong_arrays_are_refused_before_anything_is_written(bad, match):
    sponge = Sponge()
    args = dict(models=sponge.contact_models(), jacobian=np.ones((6, 7)), dq=np.ones(7), twist=np.zeros(6),
                p=np.array([0.63, 0.0, 0.43]), R=np.eye(3), tau=np.arange(7.0), wrench=np.zeros(6),
                R_log=np.zeros((3, 3)))
    args.update(bad(args))
    before = {k: np.array(v) for k, v in args.items() if k in ("twist", "tau", "wrench")}
    state = sponge.model_array.copy()
    with pytest.raises((TypeError, ValueError), match=match):
        _substep.contact_substep(*args.values())
    for k, v in before.items():
        np.testing.assert_array_equal(args[k], v)
    np.testing.assert_array_equal(sponge.model_array, state)
    with pytest.raises(TypeError, match=r"takes 9 arguments, got 2"):
        _substep.contact_substep(args["models"], args["jacobian"])


def test_more_models_than_the_kernel_takes_are_refused_and_a_composite_of_them_falls_back_to_python():
    many = [Sponge(SpongeParams(top_center_m=(0.1 * i, 0.0, 0.4))) for i in range(_substep.MAX_MODELS + 1)]
    out = np.zeros(6)
    with pytest.raises(ValueError, match=f"at most {_substep.MAX_MODELS} contact models"):
        _substep.environment_wrench(tuple(m.model_array for m in many), np.zeros(3), np.eye(3), np.zeros(3),
                                    np.zeros(3), out)
    scene = Composite(many)
    assert scene.contact_models() is None
    f = scene.wrench_on_tool(np.array([0.45, 0.0, 0.39]), R_DOWN, np.zeros(3), np.zeros(3), 1e-4)
    np.testing.assert_allclose(f[:3], [0.0, 0.0, 2 * 500.0 * 0.01])  # inside the blocks centred at x = 0.4 and 0.5


def test_after_reset_a_nested_composite_hands_the_plant_all_its_models_again():
    inner = Composite([Sponge(), Cone(ConeParams(apex_m=(0.3, 0.0, 0.44)))])
    scene = Composite([inner, Screw(ScrewParams(axis_xy_m=(0.9, 0.0), plate=False))])
    assert scene.prepare_step(np.array([0.63, 0.0, 0.9]), 0.01) is False  # nothing in reach: all narrowed away
    assert scene.contact_models() == ()
    scene.reset()
    assert len(scene.contact_models()) == 3
    inside = np.array([0.63, 0.0, 0.43])
    out = np.zeros(6)
    assert _substep.environment_wrench(scene.contact_models(), inside, R_DOWN, np.zeros(3), np.zeros(3), out)
    np.testing.assert_allclose(out[:3], [0.0, 0.0, 500.0 * 0.01])


def test_a_composite_takes_any_object_with_a_wrench_as_a_part():
    class Push:
        in_contact = True

        def clearance_m(self, p):
            return 0.0

        def prepare_step(self, p, reach_m):
            return True

        def wrench_on_tool(self, p, R, v, w, dt):
            return np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])

    scene = Composite([Push(), Sponge()])
    assert scene.contact_models() is None  # called through Python
    f = scene.wrench_on_tool(np.array([0.63, 0.0, 0.43]), R_DOWN, np.zeros(3), np.zeros(3), 1e-4)
    np.testing.assert_allclose(f[:3], [1.0, 0.0, 5.0])
