"""What every environment at the slave's tool tip offers the plant, and free space.

An environment is stepped by the plant at its own rate (10 kHz) through one call,

    wrench_on_tool(p, R, v, w, dt) -> (6,)

with the tool-tip position p (3,) [m], the tool orientation R (3, 3) (R_world_tool), the tip's linear velocity v
(3,) [m/s] and the tool's angular velocity w (3,) [rad/s], all in the world frame (= the slave's base frame), and
the sub-step dt [s]. It returns the wrench [fx, fy, fz, mx, my, mz] [N, N m] that the environment applies ON the
tool, world frame, moment about the tool-tip point (the controllers' h is the opposite: tool on environment).
A call advances the model's own state (friction anchors, a screw's angle), so call it once per sub-step.
`in_contact` tells whether the last call found the tip inside a body (geometric penetration, whatever the force).

Contacts never pull: every normal force is clamped >= 0 (teleop.sim_hw.environment_contact).
Scalar arithmetic on Python floats throughout (numpy on 3-vectors costs ~1 us a call).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np



class Environment(ABC):
    """A contact model at the tool tip; see the module docstring for the frames and units."""

    name = "environment"

    def __init__(self):
        self.in_contact = False

    @abstractmethod
    def wrench_on_tool(self, p: np.ndarray, R: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
        """Wrench (6,) [N, N m] the environment applies on the tool: world frame, about the tool tip."""

    def reset(self) -> None:
        """Back to the initial state (no contact, no stored deflection)."""
        self.in_contact = False


class FreeSpace(Environment):
    """Nothing to touch."""

    name = "free"

    def wrench_on_tool(self, p, R, v, w, dt):
        return np.zeros(6)
