"""The master's passivity observer and controller, on the force channel of the position-force link.

Port variables, master base frame, handle centre, per axis (translation, then rotation):
  v_m  the admittance's reference twist at the start of the cycle: the motion the link's position channel
       is given (the pose sent to the slave is its integral, master_pipeline.py), so P_m = h_r . v_m is the
       power the operator puts into the link;
  h_r  the slave's wrench as the master displays it (after the loss policy's fade and, on a long round trip,
       the force channel's low-pass and contact damping, passivity_force_channel.py): what the link's force
       channel outputs.
The force channel carries energy from the slave's port to the master's. The master observes
  W_m = E_in_slave - E_out_master + E_dissipated_master
with E_in_slave from the slave's feedback packets. Where W_m would go negative, the controller adds a damper
on the displayed wrench, h_r + alpha v_m (passivity_controller.py), which the admittance feels as extra
damping: the operator feels resistance instead of the energy a delayed force would inject. The controller
modifies the displayed force only, never the pose sent (Artigas, Ryu, Preusche et al., "Time domain
passivity control for position-force multi-DOF haptic devices with time delay", and the position-force
case of Ryu, Artigas, Preusche 2010, "A passive bilateral control scheme for a teleoperator with
time-varying communication delay", Mechatronics 20).

With no delay and a passive slave the slave's input energy nearly always covers the master's output, so alpha
is 0 but where a press is released or bounces back within the two-sample round trip of the shipped link
(README: +8.9 % of force tracking in the exploration). Pure, real-time safe.
"""

from __future__ import annotations

import numpy as np

from teleop.controllers.passivity_controller import (ENERGY_FLOOR_J, charging_gain, dissipating_gain, floor_gain,
                                                      reserve_deficit_j)
from teleop.controllers.passivity_force_channel import ForceChannelShaping
from teleop.controllers.passivity_observer import N_AXES, PortObserver
from teleop.controllers.passivity_params import PassivityParams


class MasterPassivity:
    """Force-channel observer and damper. One owner; `receive` the slave's energies, then `step` once a cycle."""

    def __init__(self, params: PassivityParams, dt_s: float):
        self.params = params
        self.enabled = params.enabled
        self.dt_s = float(dt_s)
        self.observer = PortObserver(N_AXES)
        self._max = params.upper_bounds(params.max_damping_n_s_per_m, params.max_damping_n_m_s_per_rad)
        self._min = params.upper_bounds(params.min_speed_m_s, params.min_speed_rad_s)
        self.reserve_j = params.energy_reserve_j
        self.charge_w = params.energy_reserve_j / params.energy_reserve_charge_s
        self.damping = [0.0] * N_AXES  # alpha of the last cycle per axis [N s/m, N m s/rad]
        # the slave's reserve, taken in at the handle and sent as input energy (step() says why)
        self.position_charge_j = [0.0] * N_AXES
        self.dissipated_power_w = 0.0  # the last cycle's, all axes
        self.shaping = ForceChannelShaping(N_AXES, self.dt_s, params.force_filter_cutoff_rtt_hz_s,
                                           params.force_filter_max_hz, params.contact_damping_stiffness_n_per_m,
                                           params.contact_damping_force_n, params.contact_damping_free_fraction,
                                           params.max_damping_n_s_per_m)

    def set_round_trip(self, rtt_ns: int) -> None:
        """The link's newest round trip [ns] (0: none yet): the force channel's shaping follows it."""
        self.shaping.set_round_trip(rtt_ns)

    def receive(self, slave_energy_in_j) -> None:
        """The slave's cumulative input energy (6,) from its newest feedback packet."""
        self.observer.receive(slave_energy_in_j)

    def step(self, wrench_displayed: np.ndarray, twist_handle: np.ndarray) -> np.ndarray:
        """The wrench to display (6,) [N, N m] for the slave's wrench h_r (6,) and the handle's reference twist
        v_m (6,) [m/s, rad/s] at the start of the cycle, both master base frame. With the layer enabled the
        wrench is shaped first on a long link (passivity_force_channel.py: low-pass and contact damping); the
        port's power is that of the wrench displayed, and the damper keeps W_m at the energy reserve
        (passivity_controller.py), W_m >= 0 with the reserve as its margin."""
        return np.array(self.step_floats(wrench_displayed.tolist(), twist_handle.tolist()))

    def step_floats(self, h: list, v: list) -> list:
        """step on floats: h, v six floats each (lists); returns the wrench to display as a list of six floats
        (h itself, changed in place, or a new list). For the pipeline, whose values are floats already."""
        obs, dt = self.observer, self.dt_s
        if self.enabled:
            h = self.shaping.step(h, v)
            self._charge_position_channel(h, v)
        w = obs.add_power([h[0] * v[0], h[1] * v[1], h[2] * v[2], h[3] * v[3], h[4] * v[4], h[5] * v[5]], dt)
        if not self.enabled:
            self.dissipated_power_w = 0.0
            return h
        power = 0.0
        max_gain, min_speed, dissipated, gains = self._max, self._min, obs.dissipated_j, self.damping
        # on a short link the bound holds: zeroing the displayed force in a sample, as often as a two-sample round
        # trip has deficits, chatters the operator's hand (exploration's force tracking +221 % against +9 %); on a
        # long link, where the shaping acts, the bound gives way to zeroing (passivity_controller.py)
        zeroing = self.shaping.active
        reserve, charge_w = self.reserve_j, self.charge_w
        for i in range(N_AXES):
            vi, wi = v[i], w[i]
            if not wi < reserve:  # the usual case on a charged axis: no damper
                gains[i] = 0.0
                continue
            hi = h[i]
            # under min_speed neither the dissipating nor the charging gain acts (both return 0 there): only what
            # is below 0 is taken out (floor_gain)
            moving = abs(vi) >= min_speed[i]
            alpha = 0.0
            p = hi * vi
            deficit = reserve_deficit_j(wi, -p * dt if p < 0.0 else 0.0, reserve)
            if deficit > 0.0:
                if moving:
                    alpha = dissipating_gain(-deficit, vi, dt, max_gain[i], min_speed[i], hi if zeroing else 0.0)
                    wi += alpha * vi * vi * dt
                # under min_speed or at the bound the damper falls short, and W itself would go below 0: what is
                # below 0 is taken out as well, at most by zeroing the displayed force on this axis
                if wi < ENERGY_FLOOR_J:
                    extra = floor_gain(wi, vi, dt, hi + alpha * vi)
                    alpha += extra
                    wi += extra * vi * vi * dt
            if moving:
                alpha += charging_gain(wi, vi, dt, reserve, charge_w, max_gain[i], min_speed[i])
            gains[i] = alpha
            if alpha:
                h[i] = hi + alpha * vi
                p = alpha * vi * vi
                dissipated[i] += p * dt
                power += p
        self.dissipated_power_w = power
        return h

    def _charge_position_channel(self, h: list, v: list) -> None:
        """The slave's energy reserve, taken in once at the handle: a light damper (charging_gain: at most
        reserve / energy_reserve_charge_s, and a share of the bound) added to the displayed wrench h in place,
        before the port's power is observed, until reserve_j has gone in on each axis. The operator's work against
        it is input energy of the position channel like any other (h . v_m > 0, in the packets' energy_in_j), so
        the slave's W_s starts with the reserve instead of 0: its free-space flow under min_force_n (the JR3's
        noise, on which no admittance can act) spends that margin instead of taking W_s below 0 (-6e-6 J in the
        exploration without it). It is not booked as the master's dissipation: counted once, as the link's
        input, the two channels' balances still sum to the handle's and the slave's port energies."""
        charged, reserve, charge_w = self.position_charge_j, self.reserve_j, self.charge_w
        max_gain, min_speed, dt = self._max, self._min, self.dt_s
        for i in range(N_AXES):
            vi = v[i]
            if charged[i] < reserve and abs(vi) >= min_speed[i]:  # charging_gain is 0 under min_speed
                gain = charging_gain(charged[i], vi, dt, reserve, charge_w, max_gain[i], min_speed[i])
                if gain:
                    h[i] += gain * vi
                    charged[i] += gain * vi * vi * dt
