"""The project's exception tree: one root, a few children, each raised where its docstring says."""


class TeleopError(Exception):
    """Root of every error this project raises on purpose."""


class ConfigError(TeleopError):
    """A configuration file or value is invalid: raised at load, before anything starts.

    The message names the file, the key, the value and what would have been allowed.
    """


class ModelError(TeleopError):
    """A robot model (URDF) does not match its configuration: missing joint or frame, wrong joint count."""


class UnsafeCommand(TeleopError):
    """A control output was refused by safety shaping (non-finite value, state outside its limits).

    The command is never passed on; the caller moves to its safe state.
    """


class SimulationError(TeleopError):
    """The simulation cannot go on: a plant's state became non-finite, or one side of a parallel run stopped."""


class RunAborted(SimulationError):
    """A simulated run stopped at a cycle because one side refused to go on (UnsafeCommand, a plant that became
    non-finite, ...). Carries the side, the cycle, its time and the reason, and the record up to (not
    including) that cycle, so the run's recording and report can still be written."""

    def __init__(self, side: str, cycle: int, t_s: float, reason: str, record=None):
        super().__init__(f"{side} stopped at cycle {cycle} (t = {t_s:.3f} s): {reason}")
        self.side, self.cycle, self.t_s, self.reason, self.record = side, cycle, t_s, reason, record


class HardwareError(TeleopError):
    """A device or bus cannot be used: it does not answer at set-up, refuses its configuration, or a socket or
    bus cannot be opened. Raised by the non-real-time paths (configure, activate); the hot path reports
    faults as data (DeviceFault), never by raising."""
