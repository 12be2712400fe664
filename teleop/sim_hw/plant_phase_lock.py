"""When `teleop sim-hw` steps its plant: on a grid of whole control periods locked to the host's cycles, as a
drive synchronised to its master's SYNC samples (CiA 402 sync, EtherCAT distributed clocks).

The devices answer a host's cycle (the I/O board's command datagram, a CAN SYNC) at once with the plant's newest
state. The host's loop runs on a grid of its own at the same rate, so a plant stepping on a free-running grid has
a phase to the host's cycles that is whatever the start-up made it. Near zero, the jitter of either loop puts a
plant step now before, now after the host's cycle: one reading finds no new position (the joints stand still for
a period) and the next one two periods of motion, and a controller differentiating those readings sees a velocity
spike each time. A step that falls while the host's loop runs on the same CPU is also preempted, and delays the
next answer past the host's next read.

So (PlantSchedule) a host's cycle is answered with the state at the grid point it falls on, and then the plant
steps the period after it, with the currents just commanded, while the host's loop sleeps: the next cycle finds
exactly one step more, with half a period of margin for the host's jitter either way. The plant's time then leads
the wall clock by up to a period (about one and a half while the phase is acquired), which changes nothing it
computes (the period's currents are those the host commanded at its start). A host late by more than half a
period has the plant step without it (the robot moves on with the last currents, as a real one does). With no host
yet, the plant steps on the wall clock's grid.

PlantPhaseLock moves the grid towards the host's cycles by at most `max_shift_ns` per cycle, a fraction `gain` of
the phase error: the plant's time runs slow or fast by that much while the phase is acquired (at most half a period
in all), and not at all once it is locked (the two loops share CLOCK_MONOTONIC, so the phase does not drift).
Pure: the times come in, the steps' targets go out.
"""

from __future__ import annotations


class PlantPhaseLock:
    """The shift [ns] of the plant's grid at each host cycle that brings the grid's points onto the cycles."""

    __slots__ = ("period_ns", "gain", "max_shift_ns")

    def __init__(self, period_ns: int, gain: float = 0.25, max_shift_ns: int | None = None):
        if period_ns <= 0:
            raise ValueError(f"period_ns must be > 0, got {period_ns}")
        if not 0.0 < gain <= 1.0:
            raise ValueError(f"gain must be in (0, 1], got {gain}")
        self.period_ns = int(period_ns)
        self.gain = float(gain)
        self.max_shift_ns = int(period_ns // 20 if max_shift_ns is None else max_shift_ns)
        if self.max_shift_ns <= 0:
            raise ValueError(f"max_shift_ns must be > 0, got {self.max_shift_ns}")

    def phase_error_ns(self, cycle_ns: int, grid_ns: int) -> int:
        """How far [ns] a host cycle at cycle_ns falls after the nearest point of the grid through grid_ns, in
        [-period/2, period/2): > 0, the cycle comes after it."""
        half = self.period_ns // 2
        return (cycle_ns - grid_ns + half) % self.period_ns - half

    def shift_ns(self, cycle_ns: int, grid_ns: int) -> int:
        """The grid's shift [ns] for a host cycle at cycle_ns: > 0 moves the plant's next steps later."""
        shift = round(self.gain * self.phase_error_ns(cycle_ns, grid_ns))
        return max(-self.max_shift_ns, min(self.max_shift_ns, shift))


class PlantSchedule:
    """The plant's stepping times for one side (see the module docstring). The caller owns the plant's time
    (PlantRobotIO.t_ns, the end of its last whole period): each method takes it and returns the time to step the
    plant up to (whole periods: PlantRobotIO.step), or None; host_cycle also returns the grid's shift to add to the
    plant's time first."""

    __slots__ = ("period_ns", "lock", "host_seen")

    def __init__(self, period_ns: int, lock: PlantPhaseLock | None = None):
        self.period_ns = int(period_ns)
        self.lock = lock if lock is not None else PlantPhaseLock(period_ns)
        self.host_seen = False

    def wake_ns(self, plant_ns: int) -> int:
        """When the plant must step next if no host cycle comes first."""
        return plant_ns + (self.period_ns // 2 if self.host_seen else self.period_ns)

    def due(self, now_ns: int, plant_ns: int) -> int | None:
        """Before answering what came: the time to step up to if the plant is behind (no host yet: on the wall
        clock's grid; a host late by more than half a period: to now), else None."""
        if now_ns < self.wake_ns(plant_ns):
            return None
        return now_ns + self.period_ns // 2 if self.host_seen else now_ns

    def host_cycle(self, cycle_ns: int, plant_ns: int) -> tuple[int, int]:
        """A host's cycle at cycle_ns was answered: (the shift [ns] to add to the plant's time, the time to step up
        to after it: the period after the cycle's grid point)."""
        self.host_seen = True
        shift = self.lock.shift_ns(cycle_ns, plant_ns)
        return shift, cycle_ns + self.period_ns + self.period_ns // 2
