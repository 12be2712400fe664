"""What every environment at the slave's tool tip offers the plant, and free space.

An environment is stepped by the plant at its own rate (10 kHz) through one call,

    wrench_on_tool(p, R, v, w, dt) -> (6,)

with the tool-tip position p (3,) [m], the tool orientation R (3, 3) (R_world_tool), the tip's linear velocity v
(3,) [m/s] and the tool's angular velocity w (3,) [rad/s], all in the world frame (= the slave's base frame), and
the sub-step dt [s]. It returns the wrench [fx, fy, fz, mx, my, mz] [N, N m] that the environment applies ON the
tool, world frame, moment about the tool-tip point (the controllers' h is the opposite: tool on environment).
A call advances the model's own state (friction anchors, a screw's angle), so call it once per sub-step.
`in_contact` tells whether the last call found the tip inside a body (geometric penetration, whatever the force).

Broad phase: once per control step, before its sub-steps, `prepare_step(p, reach_m)` says whether the tip at p,
moving at most reach_m [m] within the step, could touch anything. When it cannot, the caller may skip every
call of the step: the model is left as after calls that found the tip outside (`leave()`), and its wrench and the
sensor's are zero. `clearance_m(p)` is the lower bound of the distance to the bodies it uses (0 = unknown:
always evaluate).

Contacts never pull: every normal force is clamped >= 0. The sponge, the cone and the screw are compiled
(teleop.sim_hw.environment_compiled, teleop/sim_hw/contact_models.c): `contact_models()` hands the plant their
arrays, and its fused sub-step evaluates them without a Python call. A model written in Python (contact_models()
is None) is called through wrench_on_tool.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np


class Environment(ABC):
    """A contact model at the tool tip; see the module docstring for the frames and units."""

    name = "environment"
    in_contact: bool = False

    @abstractmethod
    def wrench_on_tool(self, p: np.ndarray, R: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
        """Wrench (6,) [N, N m] the environment applies on the tool: world frame, about the tool tip."""

    def reset(self) -> None:
        """Back to the initial state (no contact, no stored deflection); a model with more state extends it."""
        self.leave()

    def clearance_m(self, p) -> float:
        """A lower bound [m] of the distance from a tip at p (3,) [m] to where this model exerts a wrench (0
        inside it, and for a model that cannot tell)."""
        return 0.0

    def prepare_step(self, p, reach_m: float) -> bool:
        """Before a control step: False when a tip at p (3,) [m] that moves at most reach_m [m] cannot touch
        anything within the step; the model is then left as out of contact (see the module docstring)."""
        if self.clearance_m(p) > reach_m:
            self.leave()
            return False
        return True

    def leave(self) -> None:
        """The state a call that finds the tip outside every body leaves behind."""
        self.in_contact = False

    def contact_models(self) -> tuple[np.ndarray, ...] | None:
        """The arrays of the compiled models that stand for this environment in the plant's fused sub-step
        (teleop.sim_hw.environment_compiled), or None: a Python model, called through wrench_on_tool."""
        return None


class FreeSpace(Environment):
    """Nothing to touch."""

    name = "free"

    def clearance_m(self, p) -> float:
        return math.inf

    def wrench_on_tool(self, p, R, v, w, dt):
        return np.zeros(6)
