"""The passivity observer of one port of the two-port link (Ryu, Kwon, Hannaford 2004; Artigas, Ryu,
Preusche et al. for the delayed, networked case).

The link between the master and the slave is a two-port network: power enters it at the master's port
(P_m = h_r . v_m, the displayed wrench times the handle's twist) and at the slave's port (P_s = -f . v_s,
the commanded motion against the measured wrench; the minus sign because the wrench is the tool's on the
environment). Each port splits its power, per axis, into input energy E_in (the integral of P while P > 0)
and output energy E_out (the integral of -P while P < 0). The network is passive if, per direction of
flow, it never gives out more than it received: at time t,

    W(t) = E_in_remote(t - T_delay) - E_out_local(t) + E_dissipated_local(t) >= 0

(Artigas, Ryu, Preusche, Hirzinger 2011, "Network representation and passivity of delayed teleoperation
systems": the time-delay power network). The remote input energy is what the peer's newest packet says:
monotone and cumulative, so a lost, late or reordered packet only shows an older, smaller value, and the
check stays conservative (the observer keeps the largest value received; a smaller one is ignored).
E_dissipated is what the local passivity controller took out (passivity_controller.py).

Per axis of the master's base frame, translation then rotation (six ports in parallel), float64 throughout.
Pure: dt and the remote energy are passed in. Real-time safe (float arithmetic on lists, no allocation but
the output arrays).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

N_AXES = 6


class PortEnergies(NamedTuple):
    """One port's energies at the end of a cycle, copies (tuples of N_AXES floats [J]): what a wrapper hands to
    the link statistics (teleop/link/energy_stats.py)."""

    energy_in_j: tuple
    energy_out_j: tuple
    peer_energy_in_j: tuple
    dissipated_j: tuple
    dissipated_power_w: float  # this cycle's, all axes [W]


class PortObserver:
    """Cumulative input, output and dissipated energy at one port [J] (per axis), and the peer's input energy."""

    def __init__(self, n_axes: int = N_AXES):
        self.n = n_axes
        self.energy_in_j = [0.0] * n_axes  # local input energy: sent to the peer every cycle
        self.energy_out_j = [0.0] * n_axes
        self.dissipated_j = [0.0] * n_axes  # by the local passivity controller
        self.remote_in_j = [0.0] * n_axes  # the peer's input energy, the largest received
        self.dropped_remote = 0  # remote energies refused (not finite or negative): counted, never used

    def receive(self, remote_in_j) -> None:
        """Take the peer's cumulative input energy (n,) from its newest packet. Monotone: a smaller value (an
        older packet, a reordering) leaves the observer as it is; a non-finite or negative one is dropped and
        counted."""
        values = remote_in_j.tolist() if isinstance(remote_in_j, np.ndarray) else [float(v) for v in remote_in_j]
        # one NaN makes the sum NaN, one inf makes it inf: two builtins instead of a check per element
        if len(values) != self.n or not min(values) >= 0.0 or not math.isfinite(sum(values)):
            self.dropped_remote += 1
            return
        kept = self.remote_in_j
        kept[:] = map(max, kept, values)  # max(k, v) is v only where v > k: each axis keeps the larger

    def add_power(self, power_w: list, dt_s: float) -> list:
        """Account one sample of the port's power [W] per axis (n floats, positive: into the link) and return
        the observed energy W [J] of every axis afterwards (n floats)."""
        e_in, e_out, remote, diss = self.energy_in_j, self.energy_out_j, self.remote_in_j, self.dissipated_j
        w = [0.0] * self.n
        for i in range(self.n):
            p = power_w[i]
            if p >= 0.0:
                e_in[i] += p * dt_s
            else:
                e_out[i] -= p * dt_s
            w[i] = remote[i] - e_out[i] + diss[i]
        return w

    def energy_j(self) -> np.ndarray:
        """W per axis (n,) [J]: the link's energy as this port sees it (>= 0: passive so far)."""
        return np.array([r - o + d for r, o, d in zip(self.remote_in_j, self.energy_out_j, self.dissipated_j)])

    def snapshot(self, dissipated_power_w: float) -> PortEnergies:
        """The energies now, copied, with the controller's power of this cycle."""
        return PortEnergies(tuple(self.energy_in_j), tuple(self.energy_out_j), tuple(self.remote_in_j),
                            tuple(self.dissipated_j), dissipated_power_w)

    def energy_in_array(self) -> np.ndarray:
        """The local input energy (n,) [J], for the packet to the peer."""
        return np.array(self.energy_in_j)
