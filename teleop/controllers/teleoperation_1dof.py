"""The two-channel force-position loop of Sec. 4 (Fig. 8) in one Cartesian axis, sampled at the control rate.

The paper's Fig. 8 assumes that the slave tracks its compliant position perfectly (x_s = x_c). The shipped
slave does not: Salisbury's stiffness controller (16)-(17) holds the tool to x_c with the task-space spring
K_k and damper D_k, and the arm's inertia along the axis (the operational-space inertia Lambda at the home
pose, operational_inertia.py) rides on that spring. With K_k of the order of the impedance's K_s the two act
in series and the operator feels less than the series of k_e and K_s alone. So the model has the inner loop:

    human      f_h = k_h (x_i - x_m) + d_h (v_i - v_m) - m_h a_m     (hand held on the handle, pulling toward
                                                                      the intent x_i; f_h is what the JR3 reads)
    master     M_m x_m'' + D_m x_m' = f_h - f_r                       (admittance, SecondOrderZOH, stiffness 0)
    link       p_d[k] = x_m[k + 1 - d_ms],  f_r[k] = f_e[k - d_sm]   (whole samples, >= 1 each way)
    impedance  M_s p_dc'' + D_s p_dc' + K_s p_dc = f_e,  x_c = p_d - p_dc            (8), (14), SecondOrderZOH
    stiffness  F = K_k (x_c - x_s) + D_k (x_c' - v_est) + Lambda x_c''               (16)-(17), once per sample
    arm        Lambda x_s'' = F - f_e                                 (continuous, F held over the sample)
    contact    f_e = k_e x_s + d_e x_s'                               (Kelvin-Voigt, contact throughout)

as the slave pipeline computes them: x_c' and x_c'' are the backward differences of the compliant reference
(q_d' and q_d'' of the pipeline), v_est the encoders' backward difference through the first-order low-pass of
the velocity estimator (cut-off velocity_cutoff_hz), and the inertia compensation M(q) q_d'' is Lambda x_c''.
Gravity and Coriolis terms are compensated exactly and do not appear; Coulomb friction, the torque-rate and
current limits, the current loop's lag and the JR3's filter are left out (the simulation has them, and
`teleop analyze` shows both side by side). The arm and the contact are one continuous system stepped with
the exact zero-order hold of F, as the 10 kHz plant steps them. At DC the springs are in series: the operator
feels 1 / (1/k_e + 1/K_k + 1/K_s).

Timing (no algebraic loop): in cycle k each side reads its sensors from the state at sample k, holds the
resulting input over [k, k+1] and steps its law. The master sends the reference it has just computed, which
the slave uses d_ms samples later: p_d[k] = x_m[k + 1 - d_ms] (with one sample each way, the state's x_m).
a_m is the handle's acceleration at the end of the last sample, x_m''(k^-) = (u[k-1] - D_m v_m[k]) / M_m: the
hand's mass loads the sensor with the acceleration the admittance gave it one sample earlier (the reason the
virtual mass must exceed the hand's, Sec. 4).

The same model describes one rotational axis (torques, angles, inertias, K'_o and the rotational K_k): read
kg as kg m^2 and N/m as N m/rad in every field; DeviceGains1DoF.from_configs fills it for axes 3-5.

The simulation-style `Teleoperation1DoF.step` is the one description of the loop; `linearise` probes it with
unit vectors to get x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k], so an analysis runs exactly the
implemented discretisation. Pure: no I/O, no clocks.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from teleop.controllers.master_params import MasterConfig
from teleop.controllers.models import slave_model
from teleop.controllers.operational_inertia import operational_space_inertia
from teleop.controllers.second_order import SecondOrderZOH, expm
from teleop.controllers.slave_params import SlaveConfig
from teleop.controllers.velocity_estimate import DEFAULT_VELOCITY_CUTOFF_HZ
from teleop.errors import ConfigError
from teleop.schema import spec, validate_instance

INPUT_NAMES = ("x_intent_m", "v_intent_m_per_s")
OUTPUT_NAMES = ("x_m_m", "f_h_n", "x_s_m", "f_e_n")
AXIS_NAMES = ("x", "y", "z", "rx", "ry", "rz")
# the cut-off of the cores' joint velocity estimate
VELOCITY_CUTOFF_HZ = DEFAULT_VELOCITY_CUTOFF_HZ


@dataclass(frozen=True)
class DeviceGains1DoF:
    """The control laws' gains at one axis, as the real-time nodes run them, the arm's inertia along it and
    the common period. For a rotational axis read kg as kg m^2 and N/m as N m/rad."""

    master_mass_kg: float = spec(gt=0, doc="M_m of the admittance")
    master_damping_n_s_per_m: float = spec(gt=0, doc="D_m of the admittance")
    slave_mass_kg: float = spec(gt=0, doc="M_s of the impedance (8)")
    slave_damping_n_s_per_m: float = spec(gt=0, doc="D_s of the impedance (8)")
    slave_stiffness_n_per_m: float = spec(ge=0, doc="K_s of the impedance (8)")
    period_s: float = spec(gt=0, le=0.01, doc="control period T of both loops")
    inner_stiffness_n_per_m: float = spec(gt=0, doc="K_k of the stiffness controller (16)")
    inner_damping_n_s_per_m: float = spec(ge=0, doc="D_k of the stiffness controller (17)")
    arm_mass_kg: float = spec(gt=0, doc="the slave arm's operational-space inertia along the axis")
    velocity_cutoff_hz: float = spec(VELOCITY_CUTOFF_HZ, gt=0, doc="the joint velocity estimate's low-pass")

    def __post_init__(self):
        validate_instance(self)

    @classmethod
    def from_configs(cls, master: MasterConfig, slave: SlaveConfig, axis: int = 0,
                     velocity_cutoff_hz: float = VELOCITY_CUTOFF_HZ) -> "DeviceGains1DoF":
        """Gains of `axis` (0-2 = x, y, z; 3-5 = rotation about x, y, z; world frame) from both sides' configs,
        with the slave's operational-space inertia at its home pose (the middle of the joint ranges when none is
        configured); the periods must agree."""
        if axis not in range(6):
            names = ", ".join(f"{i} = {n}" for i, n in enumerate(AXIS_NAMES))
            raise ConfigError(f"axis = {axis!r}: allowed 0-5 ({names})")
        if master.loop.period_ns != slave.loop.period_ns:
            raise ConfigError(
                f"loop.period_ns differs: master {master.loop.period_ns}, slave {slave.loop.period_ns}; "
                "the analysis needs one common control period"
            )
        model = slave_model(slave)
        home = slave.robot.home_q_rad
        q_home = np.array(home) if home is not None else \
            0.5 * (model.limits.position_min_rad + model.limits.position_max_rad)
        arm_mass = float(operational_space_inertia(model, q_home)[axis, axis])
        adm, imp, inner = master.admittance, slave.impedance, slave.stiffness_control
        i = axis % 3
        if axis < 3:
            m_m, d_m = adm.mass_kg[i], adm.damping_n_s_per_m[i]
            m_s, d_s, k_s = imp.mass_kg[i], imp.damping_n_s_per_m[i], imp.stiffness_n_per_m[i]
        else:
            m_m, d_m = adm.inertia_kg_m2[i], adm.damping_n_m_s_per_rad[i]
            m_s, d_s, k_s = imp.inertia_kg_m2[i], imp.damping_n_m_s_per_rad[i], imp.stiffness_n_m_per_rad[i]
        return cls(
            master_mass_kg=m_m,
            master_damping_n_s_per_m=d_m,
            slave_mass_kg=m_s,
            slave_damping_n_s_per_m=d_s,
            slave_stiffness_n_per_m=k_s,
            period_s=master.loop.period_ns * 1e-9,
            inner_stiffness_n_per_m=inner.stiffness[axis],
            inner_damping_n_s_per_m=inner.damping[axis],
            arm_mass_kg=arm_mass,
            velocity_cutoff_hz=velocity_cutoff_hz,
        )


@dataclass(frozen=True)
class Scenario1DoF:
    """The operator, the environment and the link around the two controllers.

    Defaults sit in the middle of DESIGN.md §9's ranges: a human arm of 2 kg, 15 N s/m, 500 N/m (ranges
    1-3 kg, 5-25 N s/m, 100-1000 N/m); the soft sponge at 500 N/m with light damping; one sample each way,
    the UDP exchange between two 1 kHz loops. Zero delay is refused: two loops on two PCs cannot use a
    value in the same sample it was produced on the other side.
    """

    human_mass_kg: float = spec(2.0, ge=0, doc="hand and arm mass moving with the handle")
    human_damping_n_s_per_m: float = spec(15.0, ge=0)
    human_stiffness_n_per_m: float = spec(500.0, gt=0, doc="the grip that pulls the handle toward the intent")
    env_stiffness_n_per_m: float = spec(500.0, ge=0, doc="k_e of the Kelvin-Voigt contact")
    env_damping_n_s_per_m: float = spec(5.0, ge=0, doc="d_e of the Kelvin-Voigt contact")
    delay_master_to_slave_samples: int = spec(1, ge=1, le=1000, doc="position packet, whole samples")
    delay_slave_to_master_samples: int = spec(1, ge=1, le=1000, doc="force packet, whole samples")

    def __post_init__(self):
        validate_instance(self)


@dataclass(frozen=True)
class LinearSystem:
    """x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k] at period T; u = INPUT_NAMES, y = OUTPUT_NAMES."""

    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n, 2)
    C: np.ndarray  # (4, n)
    D: np.ndarray  # (4, 2)
    state_names: tuple[str, ...]
    period_s: float


_CORE = ("x_m", "v_m", "a_m", "p_dc", "v_dc", "x_s", "v_s", "x_s[k-1]", "v_est[k-1]", "x_c[k-1]", "x_c'[k-1]")


class Teleoperation1DoF:
    """The sampled loop of Fig. 8 with the slave's inner loop; state layout in `state_names`, all quantities
    along one axis [m, m/s, N]."""

    def __init__(self, gains: DeviceGains1DoF, scenario: Scenario1DoF):
        self.gains = gains
        self.scenario = scenario
        dt = gains.period_s
        self.master = SecondOrderZOH([gains.master_mass_kg], [gains.master_damping_n_s_per_m], [0.0], dt)
        self.slave = SecondOrderZOH(
            [gains.slave_mass_kg], [gains.slave_damping_n_s_per_m], [gains.slave_stiffness_n_per_m], dt
        )
        # arm on the contact, F held: Lambda x'' + d_e x' + k_e x = F, exact ZOH (d_e = 0 allowed)
        lam, k_e, d_e = gains.arm_mass_kg, scenario.env_stiffness_n_per_m, scenario.env_damping_n_s_per_m
        e = expm(np.array([[0.0, 1.0, 0.0], [-k_e / lam, -d_e / lam, 1.0 / lam], [0.0, 0.0, 0.0]]) * dt)
        self._arm = (e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[0, 2], e[1, 2])
        self._alpha = math.exp(-2.0 * math.pi * gains.velocity_cutoff_hz * dt)
        d_ms = scenario.delay_master_to_slave_samples
        d_sm = scenario.delay_slave_to_master_samples
        n0 = len(_CORE)
        self._xh = slice(n0, n0 + d_ms - 1)  # x_m[k-1] .. x_m[k+1-d_ms], newest first
        self._fh = slice(n0 + d_ms - 1, n0 + d_ms - 1 + d_sm)  # f_e[k-1] .. f_e[k-d_sm]
        self.state_names = (
            _CORE
            + tuple(f"x_m[k-{i}]" for i in range(1, d_ms))
            + tuple(f"f_e[k-{i}]" for i in range(1, d_sm + 1))
        )
        self.n_state = len(self.state_names)

    def output(self, state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """y[k] = (x_m [m], f_h [N], x_s [m], f_e [N]) at sample k; state (n,), u = (x_intent [m], v_intent [m/s])."""
        sc = self.scenario
        x_m, v_m, a_m = state[:3]
        x_s, v_s = state[5], state[6]
        f_h = sc.human_stiffness_n_per_m * (u[0] - x_m) + sc.human_damping_n_s_per_m * (u[1] - v_m) \
            - sc.human_mass_kg * a_m
        f_e = sc.env_stiffness_n_per_m * x_s + sc.env_damping_n_s_per_m * v_s
        return np.array([x_m, f_h, x_s, f_e])

    def step(self, state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State at sample k+1 from the state (n,) and the intent u (2,) at sample k, held over the sample."""
        g = self.gains
        dt = g.period_s
        _, f_h, _, f_e = self.output(state, u)
        f_r = state[self._fh][-1]
        u_m = np.array([f_h - f_r])
        x_m, v_m = self.master.step(state[0:1], state[1:2], u_m)
        a_m = (u_m - g.master_damping_n_s_per_m * v_m) / g.master_mass_kg
        # the slave's cycle k: impedance, then the stiffness controller against the measured tool
        x_hist = state[self._xh]
        p_d = x_hist[-1] if len(x_hist) else state[0]
        p_dc, v_dc = self.slave.step(state[3:4], state[4:5], np.array([f_e]))
        x_s, v_s, x_s_prev, v_est_prev, x_c_prev, dx_c_prev = state[5:11]
        x_c = p_d - p_dc[0]
        dx_c = (x_c - x_c_prev) / dt
        ddx_c = (dx_c - dx_c_prev) / dt
        v_est = self._alpha * v_est_prev + (1.0 - self._alpha) * (x_s - x_s_prev) / dt
        force = g.inner_stiffness_n_per_m * (x_c - x_s) + g.inner_damping_n_s_per_m * (dx_c - v_est) \
            + g.arm_mass_kg * ddx_c
        a11, a12, a21, a22, b1, b2 = self._arm
        x_s_next = a11 * x_s + a12 * v_s + b1 * force
        v_s_next = a21 * x_s + a22 * v_s + b2 * force
        x_hist_next = np.concatenate((state[0:1], x_hist))[: len(x_hist)]
        return np.concatenate((
            x_m, v_m, a_m, p_dc, v_dc, [x_s_next, v_s_next, x_s, v_est, x_c, dx_c],
            x_hist_next, [f_e], state[self._fh][:-1],
        ))


def linearise(model: Teleoperation1DoF) -> LinearSystem:
    """(A, B, C, D) of the model, column by column from its own step and output on unit vectors."""
    n, m = model.n_state, len(INPUT_NAMES)
    zero_x, zero_u = np.zeros(n), np.zeros(m)
    eye_x, eye_u = np.eye(n), np.eye(m)
    A = np.column_stack([model.step(eye_x[j], zero_u) for j in range(n)])
    B = np.column_stack([model.step(zero_x, eye_u[j]) for j in range(m)])
    C = np.column_stack([model.output(eye_x[j], zero_u) for j in range(n)])
    D = np.column_stack([model.output(zero_x, eye_u[j]) for j in range(m)])
    return LinearSystem(A=A, B=B, C=C, D=D, state_names=model.state_names, period_s=model.gains.period_s)


def build_system(gains: DeviceGains1DoF, scenario: Scenario1DoF) -> LinearSystem:
    """The closed loop of Fig. 8 for these gains and this scenario as a linear discrete-time system."""
    return linearise(Teleoperation1DoF(gains, scenario))


def with_env_stiffness(scenario: Scenario1DoF, k_env_n_per_m: float) -> Scenario1DoF:
    """The same scenario against another environment stiffness [N/m]."""
    return dataclasses.replace(scenario, env_stiffness_n_per_m=float(k_env_n_per_m))
