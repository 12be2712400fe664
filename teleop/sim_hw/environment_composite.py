"""Several objects at the tool at once (the exploration scene: a sponge and a cone side by side)."""

from __future__ import annotations

import numpy as np

from teleop.sim_hw.environment_base import Environment


class Composite(Environment):
    """The sum of its parts' wrenches; in contact when any part is."""

    name = "composite"

    def __init__(self, parts: list[Environment]):
        super().__init__()
        self.parts = tuple(parts)

    def wrench_on_tool(self, p, R, v, w, dt):
        total = None
        for part in self.parts:
            wrench = part.wrench_on_tool(p, R, v, w, dt)
            if part.in_contact:
                total = wrench if total is None else total + wrench
        self.in_contact = total is not None
        return total if total is not None else np.zeros(6)

    def reset(self) -> None:
        super().reset()
        for part in self.parts:
            part.reset()
