"""Exact zero-order-hold discretisation of decoupled second-order systems m x'' + d x' + k x = u.

Used by the master admittance (k = 0), the slave impedance (8)-(9) and the Sec. 4 analysis, so that all three
run the same discrete law. Exact ZOH maps the continuous poles s to exp(s dt): for every m > 0, d > 0,
k >= 0 the discrete system is stable at any sample time (no explicit-Euler stability bound), and the
response to an input held over each sample equals the analytic solution at the sample instants. The response
to an input ramping linearly over a sample (r1, r2) is exact too: a law with a nonlinear part uses it to
interpolate that part over the sample (first-order hold) instead of holding it (impedance.py).
"""

from __future__ import annotations

import math

import numpy as np


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a Taylor series (set-up time only, small matrices)."""
    norm = float(np.abs(a).sum(axis=1).max())
    squarings = max(0, int(math.ceil(math.log2(norm))) + 4) if norm > 0 else 0
    scaled = a / (2.0**squarings)
    term = np.eye(a.shape[0])
    result = term.copy()
    for k in range(1, 20):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


class SecondOrderZOH:
    """n decoupled axes m_i x_i'' + d_i x_i' + k_i x_i = u_i, stepped exactly with u held over dt.

    mass [kg or kg m^2], damping [N s/m or N m s/rad], stiffness [N/m or N m/rad], each shape (n,); dt [s].
    """

    def __init__(self, mass, damping, stiffness, dt: float):
        mass = np.asarray(mass, dtype=float)
        damping = np.broadcast_to(np.asarray(damping, dtype=float), mass.shape)
        stiffness = np.broadcast_to(np.asarray(stiffness, dtype=float), mass.shape)
        if mass.ndim != 1:
            raise ValueError(f"mass must have shape (n,), got {mass.shape}")
        if not np.all(mass > 0) or not np.all(damping > 0) or not np.all(stiffness >= 0) or not dt > 0:
            raise ValueError(
                f"need mass > 0, damping > 0, stiffness >= 0, dt > 0; got mass={mass}, "
                f"damping={damping}, stiffness={stiffness}, dt={dt}"
            )
        self.dt = float(dt)
        self.mass = mass.copy()
        self.damping = np.array(damping)
        self.stiffness = np.array(stiffness)
        n = mass.shape[0]
        coeffs = np.empty((8, n))
        for i in range(n):
            m, d, k = mass[i], damping[i], stiffness[i]
            # state [x, v, u, u']: u' = 1/dt is an input ramping from 0 to 1 over the sample
            augmented = np.array([[0.0, 1.0, 0.0, 0.0], [-k / m, -d / m, 1.0 / m, 0.0],
                                  [0.0, 0.0, 0.0, 1.0 / dt], [0.0, 0.0, 0.0, 0.0]]) * dt
            e = expm(augmented)
            coeffs[:, i] = (e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[0, 2], e[1, 2], e[0, 3], e[1, 3])
        # x+ = a11 x + a12 v + b1 u ;  v+ = a21 x + a22 v + b2 u   (u held over the sample)
        # plus r1 du, r2 du for an input that also rises by du over the sample (from 0 at its start)
        self.a11, self.a12, self.a21, self.a22, self.b1, self.b2, self.r1, self.r2 = coeffs
        for arr in coeffs:
            arr.setflags(write=False)

    def step(self, x: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """State (x, v) after one sample with input u held; arrays of shape (n,). Real-time safe."""
        x_next = self.a11 * x + self.a12 * v + self.b1 * u
        v_next = self.a21 * x + self.a22 * v + self.b2 * u
        return x_next, v_next
