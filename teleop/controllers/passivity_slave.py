"""The slave's passivity observer and controller, on the position channel, with the drift compensation.

Port variables, per axis of the master's base frame (the frame of the feedback wrench, so that the two ports
compare the same axes; the slave's frame maps in through the clutch's R_sm and scale s):
  v_d  the motion the link commands this cycle: the change of the clutch's desired tool pose over the
       cycle (R_sm^T dp / s, R_sm^T dtheta), the delayed master motion as it arrives, held poses included;
  f    the measured wrench of the tool on the environment at the tool point (R_sm^T f_world, the h_r sent
       to the master): what the link receives at this port.
The power into the link at the slave is P_s = -f . v. The position channel carries energy from the
master's port to the slave's; the slave observes
  W_s = E_in_master - E_out_slave + E_dissipated_slave
with E_in_master from the master's command packets. Where W_s would go negative, the controller takes
beta f out of the commanded velocity (an admittance in series: the commanded motion yields to the measured
wrench, passivity_controller.py), so the slave does not push on the environment with the energy a
delayed position command would inject. It modifies the commanded motion only; the desired pose handed
to the impedance is the clutch's plus the accumulated modification, the drift.

Drift: an admittance-type controller integrates into a position offset between master and slave, which
nothing would bring back. The drift compensation of Chawda, Van Quang, O'Malley and Ryu ("Compensating
position drift in time domain passivity approach based teleoperation", IEEE Haptics Symposium 2014)
adds a velocity back toward zero drift, v_c = -drift / tau (bounded), whenever the observer has energy
to spare: its power -f . v_c is charged to the port as output energy, and where it would output more
than a share of the observed energy above the reserve E_r (passivity_controller.py), W_s - E_r, in the
sample it is scaled down to that share. In free space (f ~ 0) it costs nothing and the drift decays with
tau; in contact it spends only what the passive margin above the reserve allows (a wrench below the
sensor's noise floor, min_force, is not rationed to the share, which would stop the return at random in
free space: its cost, booked as output all the same, may spend the reserve but never takes W_s below 0).
v_c changes by at most a bounded acceleration per sample (ours, not the
paper's): the drift left by a contact is returned when the contact ends, and a return at full speed from
the first sample is a velocity step of the commanded pose that sets the arm ringing in free space.

Pure, real-time safe (floats; the output arrays are new each cycle).
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers import quaternion as quat
from teleop.controllers.passivity_controller import ENERGY_FLOOR_J, dissipating_gain, floor_gain, reserve_deficit_j
from teleop.controllers.passivity_observer import N_AXES, PortObserver
from teleop.controllers.passivity_params import PassivityParams


def _rotate(R: tuple, a: float, b: float, c: float) -> tuple[float, float, float]:
    return (R[0] * a + R[1] * b + R[2] * c, R[3] * a + R[4] * b + R[5] * c, R[6] * a + R[7] * b + R[8] * c)


class SlavePassivity:
    """Position-channel observer, series admittance and drift compensation. One owner; `receive` the master's
    energies, then `step` once a cycle between the clutch and the impedance."""

    def __init__(self, params: PassivityParams, dt_s: float, R_slave_master: np.ndarray | None = None,
                 position_scale: float = 1.0):
        self.params = params
        self.enabled = params.enabled
        self.dt_s = float(dt_s)
        self.observer = PortObserver(N_AXES)
        R = np.eye(3) if R_slave_master is None else np.asarray(R_slave_master, dtype=float)
        self._rotated = not np.array_equal(R, np.eye(3))  # most set-ups: skip the rotations
        self._R_sm = tuple(R.ravel().tolist())
        self._R_ms = tuple(R.T.ravel().tolist())
        self._scale = float(position_scale)
        self._max = params.upper_bounds(params.max_admittance_m_per_n_s, params.max_admittance_rad_per_n_m_s)
        self._min = params.upper_bounds(params.min_force_n, params.min_torque_nm)
        self._drift_speed = params.upper_bounds(params.drift_max_speed_m_s, params.drift_max_speed_rad_s)
        self._drift_rate = 1.0 / params.drift_time_constant_s
        self._drift_accel = params.upper_bounds(params.drift_max_acceleration_m_s2,
                                                params.drift_max_acceleration_rad_s2)
        self._drift_dv = tuple(a * self.dt_s for a in self._drift_accel)
        self._drift_brake2 = tuple(2.0 * a for a in self._drift_accel)
        self.drift_speed = [0.0] * N_AXES  # the drift compensation's v_c of the last cycle [m/s, rad/s]
        self._share = params.drift_energy_fraction
        self.offset = [0.0] * N_AXES  # the drift per axis, master frame [m, rad]
        self.reserve_j = params.energy_reserve_j
        self.admittance = [0.0] * N_AXES  # beta of the last cycle per axis [m/(N s), rad/(N m s)]
        self.dissipated_power_w = 0.0  # the last cycle's, all axes
        self.drift_power_w = 0.0  # the last cycle's power spent by the drift compensation, all axes
        self._last_p: tuple | None = None
        self._last_q: tuple | None = None

    def receive(self, master_energy_in_j) -> None:
        """The master's cumulative input energy (6,) from its newest command packet."""
        self.observer.receive(master_energy_in_j)

    @property
    def drift_m(self) -> float:
        """The translational drift's length [m], master frame."""
        x, y, z = self.offset[:3]
        return math.sqrt(x * x + y * y + z * z)

    def commanded(self, p_desired: np.ndarray, quat_desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The clutch's desired pose with the drift applied (slave base frame)."""
        p, q = self._commanded(p_desired.tolist(), quat_desired.tolist())
        return np.array(p), np.array(q)

    def _commanded(self, p_desired, quat_desired) -> tuple[tuple, tuple]:
        """commanded on sequences of floats, (x, y, z) and (w, x, y, z); quat_desired returned as it is without a
        rotational drift."""
        s, (o0, o1, o2, o3, o4, o5) = self._scale, self.offset
        dx, dy, dz = _rotate(self._R_sm, o0, o1, o2) if self._rotated else (o0, o1, o2)
        px, py, pz = p_desired
        p = (px + s * dx, py + s * dy, pz + s * dz)
        if not (o3 or o4 or o5):
            return p, quat_desired
        r = quat.quaternion_of(*(_rotate(self._R_sm, o3, o4, o5) if self._rotated else (o3, o4, o5)))
        return p, quat.hamilton(*r, *quat_desired)

    def fold(self, p_desired: np.ndarray, quat_desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The commanded pose for a held desired pose, and the drift zeroed: the clutch anchors at the pose the
        slave is commanded to (engaging does not jump by the drift)."""
        p, q = self.commanded(p_desired, quat_desired)
        self.offset = [0.0] * N_AXES
        self.drift_speed = [0.0] * N_AXES
        self._last_p, self._last_q = tuple(p.tolist()), tuple(q.tolist())
        return p, q

    def reset(self) -> None:
        """Drift zeroed, no previous pose (the pipeline re-anchored); the energies stay (they are cumulative)."""
        self.offset = [0.0] * N_AXES
        self.drift_speed = [0.0] * N_AXES
        self._last_p = self._last_q = None

    def step(self, p_desired: np.ndarray, quat_desired: np.ndarray, wrench_world: np.ndarray,
             engaged: bool) -> tuple[np.ndarray, np.ndarray]:
        """The desired pose to give the impedance (p (3,) [m], Q (4,), slave base frame) for the clutch's
        desired pose and the measured wrench (6,) [N, N m], tool on environment, slave base frame, tool point.
        Accounts the port's power; with the layer enabled takes the series admittance that keeps W_s >= 0 out
        of the motion and, while engaged, pulls the drift back with the energy left."""
        p, q = self.step_floats(p_desired.tolist(), quat_desired.tolist(), wrench_world.tolist(), engaged)
        return np.array(p), np.array(q)

    def step_floats(self, p_desired: list, quat_desired: list, wrench_world: list,
                    engaged: bool) -> tuple[tuple, tuple]:
        """`step` on floats, for the pipeline, which has them: p_desired (3), quat_desired (4) and wrench_world
        (6) sequences of floats, kept as they are (the next step differences against them: do not change them);
        returns (p (3 floats), Q (4 floats, quat_desired itself without a rotational drift))."""
        obs, dt, s = self.observer, self.dt_s, self._scale
        p_now, q_now = p_desired, quat_desired
        if self._last_p is None:
            self._last_p, self._last_q = p_now, q_now
        lp, lq = self._last_p, self._last_q
        dp = ((p_now[0] - lp[0]) / s, (p_now[1] - lp[1]) / s, (p_now[2] - lp[2]) / s)
        dth = quat.rotation_vector_of(*quat.hamilton(*q_now, lq[0], -lq[1], -lq[2], -lq[3]))
        self._last_p, self._last_q = p_now, q_now
        f = wrench_world
        if self._rotated:
            R = self._R_ms
            dp, dth = _rotate(R, *dp), _rotate(R, *dth)
            f = _rotate(R, f[0], f[1], f[2]) + _rotate(R, f[3], f[4], f[5])
        v_d = v0, v1, v2, v3, v4, v5 = dp[0] / dt, dp[1] / dt, dp[2] / dt, dth[0] / dt, dth[1] / dt, dth[2] / dt
        offset, rate = self.offset, self._drift_rate
        energy = obs.add_power([-f[0] * v0, -f[1] * v1, -f[2] * v2, -f[3] * v3, -f[4] * v4, -f[5] * v5], dt)
        diss = drift_power = 0.0
        if not self.enabled:
            self.dissipated_power_w = self.drift_power_w = 0.0
            return self._commanded(p_now, q_now)
        max_gain, min_force, speed, share = self._max, self._min, self._drift_speed, self._share
        dissipated, out, gains, v_last, dv_max = obs.dissipated_j, obs.energy_out_j, self.admittance, \
            self.drift_speed, self._drift_dv
        brake2, reserve = self._drift_brake2, self.reserve_j
        for i in range(N_AXES):
            fi, w, vi = f[i], energy[i], v_d[i]
            beta = 0.0
            if w < reserve:
                p = fi * vi  # the flow out of the link
                deficit = reserve_deficit_j(w, p * dt if p > 0.0 else 0.0, reserve)
                if deficit > 0.0:
                    beta = dissipating_gain(-deficit, fi, dt, max_gain[i], min_force[i], -vi)
                    # under the noise floor or at the bound the admittance falls short, and W itself would go below
                    # 0 (the reserve spent, or not in yet at the start): what is below 0 is taken out as well, at
                    # most by holding the commanded motion on this axis for the sample
                    beta += floor_gain(w + beta * fi * fi * dt, fi, dt, beta * fi - vi)
            gains[i] = beta
            u = 0.0
            if beta:
                u = -beta * fi
                p = beta * fi * fi
                dissipated[i] += p * dt
                w += p * dt
                diss += p
            o = offset[i]
            v_c = 0.0
            if engaged and o:
                v_c = -o * rate
                bound = speed[i]
                v_c = bound if v_c > bound else (-bound if v_c < -bound else v_c)
                brake = brake2[i] * (o if o > 0.0 else -o)  # (the speed it can still stop from within |o|)^2
                if v_c * v_c > brake:
                    v_c = math.sqrt(brake) if v_c > 0.0 else -math.sqrt(brake)
                hi = v_last[i] + dv_max[i]
                lo = hi - 2.0 * dv_max[i]
                v_c = hi if v_c > hi else (lo if v_c < lo else v_c)
                cost_w = fi * v_c  # the power the link gives out through v_c (-P of the port)
                if cost_w > 0.0:
                    # below min_force the wrench is the sensor's noise: rationing it to the share would stop the
                    # return at random in free space; it may spend the reserve, never W below 0 (ENERGY_FLOOR_J:
                    # spent down to exactly 0, the float sum W lands a rounding on either side of it)
                    if fi >= min_force[i] or fi <= -min_force[i]:
                        budget_w = share * (w - reserve) / dt if w > reserve else 0.0  # the reserve is not spent
                    else:
                        budget_w = (w - ENERGY_FLOOR_J) / dt if w > ENERGY_FLOOR_J else 0.0
                    if cost_w > budget_w:
                        v_c *= budget_w / cost_w
                        cost_w = budget_w
                    out[i] += cost_w * dt
                    w -= cost_w * dt
                    drift_power += cost_w
                u += v_c
            v_last[i] = v_c
            if u:
                offset[i] = o + u * dt
        self.dissipated_power_w = diss
        self.drift_power_w = drift_power
        return self._commanded(p_now, q_now)
