"""An environment whose contact law is compiled (teleop/sim_hw/contact_models.c).

Its parameters and state live in one float64 array, `model_array`, laid out by the C file's slot table for its
kind (`_substep.ENVIRONMENT_LAYOUTS`, the one definition of the layout). Two paths run the same compiled law:
`wrench_on_tool`, the Environment interface, and the plant's fused sub-step (`RobotPlant.step` with an
environment whose `contact_models()` is not None), which adds the tool's twist, J^T w and the sensor log in the
same call. What stays in Python is what runs once per control step or less: construction, the broad phase
(`clearance_m`), `leave` and `reset`, and the read-outs of the state.
"""

from __future__ import annotations

import numpy as np

from teleop.sim_hw import _substep
from teleop.sim_hw.environment_base import Environment


def _vector3(x, name: str) -> np.ndarray:
    a = np.ascontiguousarray(x, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{name} must be 3 numbers, got {x!r}")
    return a


class CompiledEnvironment(Environment):
    """Base of the compiled models; `kind` is the name of its slot table ('sponge', 'cone', 'screw')."""

    kind: str

    def __init__(self, values: dict[str, float]):
        layout = _substep.ENVIRONMENT_LAYOUTS[self.kind]
        self._slots: dict[str, int] = layout["slots"]
        missing = set(self._slots) - set(values) - {"kind", "in_contact"} - set(self._state_slots())
        if missing:  # a parameter slot nobody sets would silently be 0
            raise ValueError(f"{type(self).__name__}: no value for the slots {sorted(missing)}")
        self.model_array = np.zeros(layout["length"])
        self.model_array[self._slots["kind"]] = layout["kind"]
        for name, value in values.items():
            self.model_array[self._slots[name]] = value
        self._in_contact = self._slots["in_contact"]
        self._models = (self.model_array,)
        self._wrench = np.zeros(6)

    def _state_slots(self) -> tuple[str, ...]:
        """The slots of the state, which start at 0 (reset sets any other start value)."""
        return ()

    def _get(self, slot: str) -> float:
        return float(self.model_array[self._slots[slot]])

    def _set(self, slot: str, value: float) -> None:
        self.model_array[self._slots[slot]] = value

    @property
    def in_contact(self) -> bool:
        return bool(self.model_array[self._in_contact])

    @in_contact.setter
    def in_contact(self, value: bool) -> None:
        self.model_array[self._in_contact] = 1.0 if value else 0.0

    def contact_models(self) -> tuple[np.ndarray, ...]:
        """The arrays the compiled sub-step evaluates (and advances) for this environment."""
        return self._models

    def wrench_on_tool(self, p, R, v, w, dt):
        try:
            _substep.environment_wrench(self._models, p, R, v, w, self._wrench)
        except (TypeError, ValueError):  # not float64 arrays: convert, or say which argument was wrong
            R_array = np.asarray(R, dtype=float)
            if R_array.shape != (3, 3):
                raise ValueError(f"R must be a 3x3 rotation, got {R!r}") from None
            _substep.environment_wrench(self._models, _vector3(p, "p"), R_array, _vector3(v, "v"),
                                        _vector3(w, "w"), self._wrench)
        return self._wrench.copy()
