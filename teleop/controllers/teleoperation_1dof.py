"""The two-channel force-position loop of Sec. 4 (Fig. 8) in one Cartesian axis, sampled at the control rate.

Perfect position tracking on both sides (x_m = x_r, x_s = x_c), as the paper assumes for Fig. 8, leaves a
chain of linear blocks, each stepped once per sample T:

    human      f_h = k_h (x_i - x_m) + d_h (v_i - v_m) - m_h a_m     (hand held on the handle, pulling toward
                                                                      the intent x_i; f_h is what the JR3 reads)
    master     M_m x_m'' + D_m x_m' = f_h - f_r                       (admittance, SecondOrderZOH, stiffness 0)
    link       p_d[k] = x_m[k - d_ms],  f_r[k] = f_e[k - d_sm]       (whole samples, >= 1 each way)
    slave      M_s p_dc'' + D_s p_dc' + K_s p_dc = f_e,  x_s = p_d - p_dc        (8), (14), SecondOrderZOH
    contact    f_e = k_e x_s + d_e v_s                                (Kelvin-Voigt, contact throughout)

Timing (no algebraic loop): in cycle k each side reads its sensor from the state at sample k, holds the
resulting input over [k, k+1] and steps its law. The master sends the reference it has just computed, the
robot reaches it one sample later, so the tool's position at sample k is x_m[k - d_ms] - p_dc[k] with
d_ms = 1 for a packet that arrives within the period. a_m is the handle's acceleration at the end of the last
sample, x_m''(k^-) = (u[k-1] - D_m v_m[k]) / M_m: the hand's mass loads the sensor with the acceleration the
admittance gave it one sample earlier (the reason the virtual mass must exceed the hand's, Sec. 4).

The simulation-style `Teleoperation1DoF.step` is the one description of the loop; `linearise` probes it with
unit vectors to get x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k], so an analysis runs exactly the
implemented discretisation. Pure: no I/O, no clocks.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from teleop.controllers.master_params import MasterConfig
from teleop.controllers.second_order import SecondOrderZOH
from teleop.controllers.slave_params import SlaveConfig
from teleop.errors import ConfigError
from teleop.schema import spec, validate_instance

INPUT_NAMES = ("x_intent_m", "v_intent_m_per_s")
OUTPUT_NAMES = ("x_m_m", "f_h_n", "x_s_m", "f_e_n")


@dataclass(frozen=True)
class DeviceGains1DoF:
    """The control laws' gains at one axis, as the real-time nodes run them, and the common period."""

    master_mass_kg: float = spec(gt=0, doc="M_m of the admittance")
    master_damping_n_s_per_m: float = spec(gt=0, doc="D_m of the admittance")
    slave_mass_kg: float = spec(gt=0, doc="M_s of the impedance (8)")
    slave_damping_n_s_per_m: float = spec(gt=0, doc="D_s of the impedance (8)")
    slave_stiffness_n_per_m: float = spec(ge=0, doc="K_s of the impedance (8)")
    period_s: float = spec(gt=0, le=0.01, doc="control period T of both loops")

    def __post_init__(self):
        validate_instance(self)

    @classmethod
    def from_configs(cls, master: MasterConfig, slave: SlaveConfig, axis: int = 0) -> "DeviceGains1DoF":
        """Gains of `axis` (0 = x, 1 = y, 2 = z, world frame) from both sides' configs; the periods must agree."""
        if axis not in (0, 1, 2):
            raise ConfigError(f"axis = {axis!r}: allowed 0 (x), 1 (y) or 2 (z)")
        if master.loop.period_ns != slave.loop.period_ns:
            raise ConfigError(
                f"loop.period_ns differs: master {master.loop.period_ns}, slave {slave.loop.period_ns}; "
                "the analysis needs one common control period"
            )
        return cls(
            master_mass_kg=master.admittance.mass_kg[axis],
            master_damping_n_s_per_m=master.admittance.damping_n_s_per_m[axis],
            slave_mass_kg=slave.impedance.mass_kg[axis],
            slave_damping_n_s_per_m=slave.impedance.damping_n_s_per_m[axis],
            slave_stiffness_n_per_m=slave.impedance.stiffness_n_per_m[axis],
            period_s=master.loop.period_ns * 1e-9,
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


class Teleoperation1DoF:
    """The sampled loop of Fig. 8; state layout in `state_names`, all quantities along one axis [m, m/s, N]."""

    def __init__(self, gains: DeviceGains1DoF, scenario: Scenario1DoF):
        self.gains = gains
        self.scenario = scenario
        dt = gains.period_s
        self.master = SecondOrderZOH([gains.master_mass_kg], [gains.master_damping_n_s_per_m], [0.0], dt)
        self.slave = SecondOrderZOH(
            [gains.slave_mass_kg], [gains.slave_damping_n_s_per_m], [gains.slave_stiffness_n_per_m], dt
        )
        d_ms = scenario.delay_master_to_slave_samples
        d_sm = scenario.delay_slave_to_master_samples
        self._xh = slice(5, 5 + d_ms)  # x_m[k-1] .. x_m[k-d_ms], newest first
        self._vh = slice(5 + d_ms, 5 + 2 * d_ms)
        self._fh = slice(5 + 2 * d_ms, 5 + 2 * d_ms + d_sm)  # f_e[k-1] .. f_e[k-d_sm]
        self.state_names = (
            ("x_m", "v_m", "a_m", "p_dc", "v_dc")
            + tuple(f"x_m[k-{i}]" for i in range(1, d_ms + 1))
            + tuple(f"v_m[k-{i}]" for i in range(1, d_ms + 1))
            + tuple(f"f_e[k-{i}]" for i in range(1, d_sm + 1))
        )
        self.n_state = len(self.state_names)

    def output(self, state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """y[k] = (x_m [m], f_h [N], x_s [m], f_e [N]) at sample k; state (n,), u = (x_intent [m], v_intent [m/s])."""
        sc = self.scenario
        x_m, v_m, a_m, p_dc, v_dc = state[:5]
        f_h = sc.human_stiffness_n_per_m * (u[0] - x_m) + sc.human_damping_n_s_per_m * (u[1] - v_m) \
            - sc.human_mass_kg * a_m
        x_s = state[self._xh][-1] - p_dc
        v_s = state[self._vh][-1] - v_dc
        f_e = sc.env_stiffness_n_per_m * x_s + sc.env_damping_n_s_per_m * v_s
        return np.array([x_m, f_h, x_s, f_e])

    def step(self, state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State at sample k+1 from the state (n,) and the intent u (2,) at sample k, held over the sample."""
        _, f_h, _, f_e = self.output(state, u)
        f_r = state[self._fh][-1]
        u_m = np.array([f_h - f_r])
        x_m, v_m = self.master.step(state[0:1], state[1:2], u_m)
        a_m = (u_m - self.gains.master_damping_n_s_per_m * v_m) / self.gains.master_mass_kg
        p_dc, v_dc = self.slave.step(state[3:4], state[4:5], np.array([f_e]))
        return np.concatenate((
            x_m, v_m, a_m, p_dc, v_dc,
            state[0:1], state[self._xh][:-1],
            state[1:2], state[self._vh][:-1],
            [f_e], state[self._fh][:-1],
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
