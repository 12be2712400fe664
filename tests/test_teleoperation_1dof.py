"""The sampled 1-DoF loop of Sec. 4 (Fig. 8) and its analysis: stability, stable k_e range, displayed stiffness."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from teleop.controllers.models import slave_model
from teleop.controllers.operational_inertia import operational_space_inertia
from teleop.controllers.teleoperation_1dof import (
    VELOCITY_CUTOFF_HZ,
    DeviceGains1DoF,
    Scenario1DoF,
    Teleoperation1DoF,
    build_system,
    linearise,
    with_env_stiffness,
)
from teleop.controllers.teleoperation_1dof_analysis import (
    displayed_impedance,
    displayed_stiffness,
    series_stiffness,
    spectral_radius,
    stable_env_stiffness_range,
)
from teleop.controllers.velocity_estimate import DEFAULT_VELOCITY_CUTOFF_HZ
from teleop.errors import ConfigError
from teleop.rt.config import load_master_config, load_slave_config

CONFIG = Path(__file__).resolve().parents[1] / "config"
SPONGE, ALUMINIUM = 500.0, 5.0e4


@pytest.fixture(scope="module")
def gains() -> DeviceGains1DoF:
    """The shipped configs' x-axis gains."""
    return DeviceGains1DoF.from_configs(load_master_config(CONFIG / "master.toml"),
                                        load_slave_config(CONFIG / "slave.toml"))


def reference_gains(gains: DeviceGains1DoF) -> DeviceGains1DoF:
    """Fixed gains (not the shipped ones, which get tuned) for tests of the analysis's behaviour."""
    return dataclasses.replace(gains, master_mass_kg=4.0, master_damping_n_s_per_m=25.0, slave_mass_kg=2.0,
                               slave_damping_n_s_per_m=250.0, slave_stiffness_n_per_m=2000.0,
                               inner_stiffness_n_per_m=4000.0, inner_damping_n_s_per_m=80.0, arm_mass_kg=12.5)


def delays(d_ms: int, d_sm: int | None = None, **kw) -> Scenario1DoF:
    return Scenario1DoF(delay_master_to_slave_samples=d_ms,
                        delay_slave_to_master_samples=d_ms if d_sm is None else d_sm, **kw)


def rho(gains, scenario, k_env) -> float:
    return spectral_radius(build_system(gains, with_env_stiffness(scenario, k_env)))


def test_gains_come_from_the_configs_axis(gains):
    master = load_master_config(CONFIG / "master.toml")
    slave = load_slave_config(CONFIG / "slave.toml")
    assert gains.master_mass_kg == master.admittance.mass_kg[0]
    assert gains.master_damping_n_s_per_m == master.admittance.damping_n_s_per_m[0]
    assert gains.slave_mass_kg == slave.impedance.mass_kg[0]
    assert gains.slave_damping_n_s_per_m == slave.impedance.damping_n_s_per_m[0]
    assert gains.slave_stiffness_n_per_m == slave.impedance.stiffness_n_per_m[0]
    assert gains.inner_stiffness_n_per_m == slave.stiffness_control.stiffness[0]
    assert gains.inner_damping_n_s_per_m == slave.stiffness_control.damping[0]
    assert gains.period_s == pytest.approx(master.loop.period_ns * 1e-9)
    # the operational-space inertia along x at the home pose: a force of 1 N along x, all else held, accelerates
    # the tool by 1 / Lambda_xx
    assert gains.arm_mass_kg == pytest.approx(
        operational_space_inertia(slave_model(slave), np.array(slave.robot.home_q_rad))[0, 0], rel=1e-12)
    assert gains.velocity_cutoff_hz == VELOCITY_CUTOFF_HZ == DEFAULT_VELOCITY_CUTOFF_HZ


def test_a_rotational_axis_takes_the_rotational_gains():
    master = load_master_config(CONFIG / "master.toml")
    slave = load_slave_config(CONFIG / "slave.toml")
    g = DeviceGains1DoF.from_configs(master, slave, axis=5)
    assert g.master_mass_kg == master.admittance.inertia_kg_m2[2]
    assert g.master_damping_n_s_per_m == master.admittance.damping_n_m_s_per_rad[2]
    assert g.slave_mass_kg == slave.impedance.inertia_kg_m2[2]
    assert g.slave_damping_n_s_per_m == slave.impedance.damping_n_m_s_per_rad[2]
    assert g.slave_stiffness_n_per_m == slave.impedance.stiffness_n_m_per_rad[2]
    assert g.inner_stiffness_n_per_m == slave.stiffness_control.stiffness[5]
    assert g.arm_mass_kg == pytest.approx(
        operational_space_inertia(slave_model(slave), np.array(slave.robot.home_q_rad))[5, 5], rel=1e-12)
    with pytest.raises(ConfigError, match="axis = 6"):
        DeviceGains1DoF.from_configs(master, slave, axis=6)


def test_operational_space_inertia_is_the_mass_a_force_at_the_tool_meets():
    # Lambda = (J M^-1 J^T)^-1: a wrench w at the tool accelerates the tool by Lambda^-1 w (at rest, no gravity)
    import pinocchio as pin

    slave = load_slave_config(CONFIG / "slave.toml")
    model = slave_model(slave)
    q = np.array(slave.robot.home_q_rad)
    lam = operational_space_inertia(model, q)
    np.testing.assert_allclose(lam, lam.T, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(lam) > 0)
    wrench = np.array([3.0, -1.0, 2.0, 0.1, 0.2, -0.05])
    jac = pin.computeFrameJacobian(model.model, model.data, q, model.frame_id("tool"),
                                   pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    mass = pin.crba(model.model, model.data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    ddq = np.linalg.solve(mass, jac.T @ wrench)
    np.testing.assert_allclose(jac @ ddq, np.linalg.solve(lam, wrench), rtol=1e-9)


def test_different_periods_on_the_two_sides_are_refused():
    master = load_master_config(CONFIG / "master.toml")
    slave = load_slave_config(CONFIG / "slave.toml")
    slave = dataclasses.replace(slave, loop=dataclasses.replace(slave.loop, period_ns=500_000))
    with pytest.raises(ConfigError, match="period_ns"):
        DeviceGains1DoF.from_configs(master, slave)


@pytest.mark.parametrize("field, value, allowed", [
    ("delay_master_to_slave_samples", 0, ">= 1"),
    ("delay_slave_to_master_samples", 0, ">= 1"),
    ("delay_master_to_slave_samples", 1.5, "integer"),
    ("human_mass_kg", -1.0, ">= 0"),
    ("human_stiffness_n_per_m", 0.0, "> 0"),
    ("env_damping_n_s_per_m", math.nan, "finite"),
])
def test_zero_delay_and_unphysical_scenarios_are_refused_naming_the_field(field, value, allowed):
    with pytest.raises(ConfigError) as info:
        Scenario1DoF(**{field: value})
    assert field in str(info.value) and allowed in str(info.value)


def test_state_holds_both_delay_lines():
    model = Teleoperation1DoF(DeviceGains1DoF(4.0, 25.0, 2.0, 250.0, 2000.0, 1e-3, 4000.0, 80.0, 12.5), delays(3, 2))
    assert model.n_state == 11 + (3 - 1) + 2
    assert len(set(model.state_names)) == model.n_state


@pytest.mark.parametrize("d_ms, d_sm", [(1, 1), (3, 2)])
def test_link_delays_position_and_force_by_whole_samples(gains, d_ms, d_sm):
    model = Teleoperation1DoF(gains, delays(d_ms, d_sm, env_stiffness_n_per_m=0.0))
    fed_back = model.state_names.index(f"f_e[k-{d_sm}]")
    x_c, p_dc = model.state_names.index("x_c[k-1]"), model.state_names.index("p_dc")
    state, x_m, f_e, f_r = np.zeros(model.n_state), [], [], []
    for k in range(40):
        if k == 20:  # from here on the contact is a sponge: the fed-back force grows, the state goes on
            model = Teleoperation1DoF(gains, delays(d_ms, d_sm, env_stiffness_n_per_m=SPONGE))
        intent = np.array([0.01 * math.sin(0.3 * k), 0.0])
        y = model.output(state, intent)
        x_m.append(y[0])
        f_e.append(y[3])
        f_r.append(state[fed_back])
        state = model.step(state, intent)
        # the slave's compliant reference of cycle k plus its offset is the master's x_m[k + 1 - d_ms]
        assert state[x_c] + state[p_dc] == pytest.approx(x_m[k + 1 - d_ms] if k + 1 >= d_ms else 0.0, abs=1e-15)
    assert max(abs(f) for f in f_e) > 0
    np.testing.assert_allclose(f_r[d_sm:], f_e[:-d_sm], rtol=0, atol=1e-15)


def test_linear_system_reproduces_the_step_it_was_probed_from(gains):
    model = Teleoperation1DoF(gains, delays(2, 3, env_stiffness_n_per_m=ALUMINIUM))
    system = linearise(model)
    rng = np.random.default_rng(7)
    for _ in range(5):
        x, u = rng.normal(size=model.n_state), rng.normal(size=2)
        np.testing.assert_allclose(system.A @ x + system.B @ u, model.step(x, u), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(system.C @ x + system.D @ u, model.output(x, u), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("k_slave", [2000.0, 800.0])
@pytest.mark.parametrize("k_env", [0.0, 50.0, SPONGE, 2000.0, ALUMINIUM, 1e6])
def test_dc_displayed_stiffness_is_environment_inner_and_impedance_springs_in_series(gains, k_env, k_slave):
    g = dataclasses.replace(reference_gains(gains), slave_stiffness_n_per_m=k_slave)
    shown = displayed_stiffness(build_system(g, delays(2, 1, env_stiffness_n_per_m=k_env)))
    assert shown == pytest.approx(series_stiffness(k_env, g.inner_stiffness_n_per_m, k_slave), rel=1e-9, abs=1e-9)


def test_series_stiffness_of_springs():
    assert series_stiffness(2000.0, 2000.0) == pytest.approx(1000.0)
    assert series_stiffness(5e4, 4000.0, 2000.0) == pytest.approx(1 / (1 / 5e4 + 1 / 4000 + 1 / 2000))
    assert series_stiffness(0.0, 2000.0) == 0.0
    assert series_stiffness(math.inf, 2000.0) == 2000.0


def test_a_stiffer_inner_loop_displays_the_wall_stiffer_toward_the_impedance_alone(gains):
    g = reference_gains(gains)
    inner = [dataclasses.replace(g, inner_stiffness_n_per_m=k, inner_damping_n_s_per_m=d)
             for k, d in ((4000.0, 80.0), (2e4, 400.0), (1e5, 2000.0))]
    shown = [displayed_stiffness(build_system(gi, delays(1, env_stiffness_n_per_m=ALUMINIUM))) for gi in inner]
    assert shown[0] < shown[1] < shown[2] < series_stiffness(ALUMINIUM, g.slave_stiffness_n_per_m)


def test_pressing_on_the_sponge_settles_to_the_series_stiffness(gains):
    # time domain, through the step itself: hold the intent 1 cm into the sponge until the loop settles
    model = Teleoperation1DoF(gains, delays(1, env_stiffness_n_per_m=SPONGE))
    state, intent = np.zeros(model.n_state), np.array([0.01, 0.0])
    for _ in range(8000):
        state = model.step(state, intent)
    x_m, f_h, x_s, f_e = model.output(state, intent)
    assert f_h / x_m == pytest.approx(
        series_stiffness(SPONGE, gains.inner_stiffness_n_per_m, gains.slave_stiffness_n_per_m), rel=1e-6)
    assert f_e == pytest.approx(f_h, rel=1e-6)  # static: the hand holds what the sponge pushes back
    # the slave yields by p_dc = f_e / K_s and its tool lags the compliant reference by f_e / K_k
    assert x_m - x_s == pytest.approx(f_e / gains.slave_stiffness_n_per_m + f_e / gains.inner_stiffness_n_per_m,
                                      rel=1e-6)


@pytest.mark.parametrize("k_env", [0.0, 100.0, SPONGE])
def test_free_space_and_soft_environment_are_stable_with_the_shipped_gains(gains, k_env):
    assert rho(gains, Scenario1DoF(), k_env) < 1.0


def test_stiff_enough_environment_destabilises_and_the_boundary_is_a_real_transition(gains):
    found = stable_env_stiffness_range(gains, Scenario1DoF())
    k_max = found.k_env_max_n_per_m
    assert found.stable_at_zero and k_max is not None
    # any further stable band lies far beyond real materials: where the arm's contact resonance on the wall,
    # sqrt(k_e / Lambda), is near twice the Nyquist frequency and aliases onto DC in the 1 kHz samples
    assert all(start > 1e8 for start, _ in found.intervals[1:])
    assert ALUMINIUM < k_max < 1e7
    assert rho(gains, Scenario1DoF(), k_max * (1 - 1e-6)) < 1.0 < rho(gains, Scenario1DoF(), k_max * (1 + 1e-6))
    assert rho(gains, Scenario1DoF(), 10 * k_max) > 1.0


def test_a_stable_set_with_gaps_is_reported_interval_by_interval(gains):
    # four samples each way, for these gains: the loop's stability switches twice more above the first boundary
    gains = reference_gains(gains)
    scenario = delays(4)
    found = stable_env_stiffness_range(gains, scenario, 10.0, 1e7, 20)
    assert not found.is_interval and len(found.intervals) >= 2
    assert found.intervals[0][0] == 0.0 and found.intervals[0][1] == found.k_env_max_n_per_m
    for start, end in found.intervals[1:]:
        assert rho(gains, scenario, start * (1 - 1e-6)) > 1.0 > rho(gains, scenario, start * (1 + 1e-6))
        assert rho(gains, scenario, end * (1 - 1e-6)) < 1.0 < rho(gains, scenario, end * (1 + 1e-6))


def test_stability_depends_on_the_round_trip_only(gains):
    for k_env in (SPONGE, ALUMINIUM, 2e5):
        radii = [rho(gains, delays(d_ms, 5 - d_ms), k_env) for d_ms in (1, 2, 4)]
        assert radii == pytest.approx([radii[0]] * 3, rel=1e-9)


@pytest.mark.parametrize("setting, d_values", [
    ("shipped", (20, 25, 30)),
    ("damped master, stiffer slave, light hand", (10, 15, 20)),
])
def test_more_delay_never_enlarges_the_stable_range_when_delay_limited(gains, setting, d_values):
    # once the round trip is long enough for the master's delayed spring to set the boundary
    g, extra = gains, {}
    if setting != "shipped":
        g = dataclasses.replace(gains, master_damping_n_s_per_m=60.0, slave_stiffness_n_per_m=5000.0)
        extra = {"human_mass_kg": 1.0}
    k_max = [stable_env_stiffness_range(g, delays(d, **extra), 10.0, 1e7, 10).k_env_max_n_per_m
             for d in d_values]
    assert all(k is not None for k in k_max)
    assert all(longer <= shorter for shorter, longer in zip(k_max, k_max[1:])), k_max


def test_short_delays_do_not_shrink_the_stable_range_monotonically(gains):
    # the analysis assumes no monotonicity: at a short round trip the phase at the slave's contact resonance
    # decides, and five samples each way tolerate a stiffer environment than four, for these gains
    gains = reference_gains(gains)
    four = stable_env_stiffness_range(gains, delays(4), 1e4, 1e7, 10).k_env_max_n_per_m
    five = stable_env_stiffness_range(gains, delays(5), 1e4, 1e7, 10).k_env_max_n_per_m
    assert five > 2 * four


def test_hand_heavier_than_the_virtual_mass_cannot_be_displayed(gains):
    # the paper's Sec. 4: the master's target inertia is bounded below by stability
    m = gains.master_mass_kg
    assert rho(gains, Scenario1DoF(human_mass_kg=0.9 * m), 0.0) < 1.0
    assert rho(gains, Scenario1DoF(human_mass_kg=1.1 * m), 0.0) > 1.0


def test_the_handle_turns_stably_only_with_a_virtual_inertia_above_the_hands():
    # the rotational analogue: the master's rotational admittance about z against a wrist of inertia I_h, and
    # the shipped inertia stays stable on the screw's socket (50 N m/rad) with a wide margin
    g = DeviceGains1DoF.from_configs(load_master_config(CONFIG / "master.toml"),
                                     load_slave_config(CONFIG / "slave.toml"), axis=5)
    wrist = {"human_damping_n_s_per_m": 0.2, "human_stiffness_n_per_m": 5.0, "env_damping_n_s_per_m": 0.1}
    i_m = g.master_mass_kg
    assert rho(g, Scenario1DoF(human_mass_kg=0.9 * i_m, **wrist), 0.0) < 1.0
    assert rho(g, Scenario1DoF(human_mass_kg=1.1 * i_m, **wrist), 0.0) > 1.0
    found = stable_env_stiffness_range(g, Scenario1DoF(human_mass_kg=0.005, **wrist), 0.1, 1e5, 10)
    assert found.k_env_max_n_per_m > 4 * 50.0


def test_displayed_impedance_belongs_to_the_device_not_to_the_operator_input(gains):
    system = build_system(gains, delays(1, env_stiffness_n_per_m=SPONGE))
    freqs = np.array([0.0, 0.5, 5.0, 50.0])
    via_position = displayed_impedance(system, freqs, input_index=0)
    via_velocity = displayed_impedance(system, freqs, input_index=1)
    np.testing.assert_allclose(via_velocity, via_position, rtol=1e-8)
    assert via_position[0] == pytest.approx(displayed_stiffness(system), rel=1e-12)
    # well above the contact's corner the handle's virtual mass is what the hand feels: |Z| ~ M_m w^2
    w = 2 * math.pi * 50.0
    assert abs(via_position[-1]) == pytest.approx(gains.master_mass_kg * w**2, rel=0.2)
