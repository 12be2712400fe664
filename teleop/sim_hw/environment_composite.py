"""Several objects at the tool at once (the exploration scene: a sponge and a cone side by side)."""

from __future__ import annotations

import numpy as np

from teleop.sim_hw.environment_base import Environment


class Composite(Environment):
    """The sum of its parts' wrenches; in contact when any part is.

    `prepare_step` narrows the calls of the step to the parts within reach (all parts until it is first called).
    """

    name = "composite"

    def __init__(self, parts: list[Environment]):
        super().__init__()
        self.parts = tuple(parts)
        self._active = self.parts

    def clearance_m(self, p) -> float:
        return min(part.clearance_m(p) for part in self.parts)

    def prepare_step(self, p, reach_m: float) -> bool:
        self._active = tuple(part for part in self.parts if part.prepare_step(p, reach_m))
        if not self._active:
            self.in_contact = False
        return bool(self._active)

    def leave(self) -> None:
        for part in self.parts:
            part.leave()
        self.in_contact = False

    def wrench_on_tool(self, p, R, v, w, dt):
        total = None
        for part in self._active:
            wrench = part.wrench_on_tool(p, R, v, w, dt)
            if part.in_contact:
                total = wrench if total is None else total + wrench
        self.in_contact = total is not None
        return total if total is not None else np.zeros(6)

    def reset(self) -> None:
        super().reset()
        self._active = self.parts
        for part in self.parts:
            part.reset()
