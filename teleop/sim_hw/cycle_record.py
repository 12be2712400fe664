"""The per-cycle record of a lockstep run: one preallocated numpy column per quantity, filled by cycle index.

Frames: "master base" and "slave base" are each robot's world frame; every slave quantity is in the slave base
frame, every master quantity in the master base frame. Quaternions are [w, x, y, z]. Wrenches are
[fx, fy, fz, mx, my, mz] in [N, N m]: the operator's on the handle, the tool's on the environment.

Filling costs no allocation: `rec.slave_q_rad[k] = q` copies into the preallocated row. Float columns start
as NaN, so a quantity the runner never set is visible as such; integer and boolean columns start at 0/False.
`pack` lays several float columns side by side in one block, so that a runner fills all of them for a cycle with
one np.concatenate (the columns become views of the block; nothing else changes).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

PHASE_FREE_SPACE = 0
PHASE_CONTACT = 1

MASTER_JOINTS = "master_joints"
SLAVE_JOINTS = "slave_joints"


@dataclass(frozen=True)
class Field:
    """One column: `width` 1 is stored as shape (n,), an int w as (n, w), a joint-count name as (n, n_joints)."""

    name: str
    width: int | str
    dtype: type
    doc: str


FIELDS: tuple[Field, ...] = (
    Field("t_s", 1, np.float64, "cycle time on the virtual clock [s]"),
    Field("phase", 1, np.int8, "0 free space, 1 contact (set by the runner)"),
    Field("engaged", 1, np.bool_, "the clutch couples the slave to the master"),
    Field("master_state", 1, np.int8, "the master core's node state (teleop.controllers.node_state.NodeState)"),
    Field("slave_state", 1, np.int8, "the slave core's node state"),
    # master, master base frame
    Field("master_q_rad", MASTER_JOINTS, np.float64, "measured joint positions [rad]"),
    Field("master_q_ref_rad", MASTER_JOINTS, np.float64, "joint references of the partitioned IK [rad]"),
    Field("master_current_a", MASTER_JOINTS, np.float64, "motor current setpoints [A]"),
    Field("master_p_handle_m", 3, np.float64, "handle position, master base [m]"),
    Field("master_quat_handle", 4, np.float64, "handle orientation [w, x, y, z], master base"),
    Field("master_p_ref_m", 3, np.float64, "admittance reference position, master base [m]"),
    Field("master_quat_ref", 4, np.float64, "admittance reference orientation [w, x, y, z], master base"),
    Field("master_wrench_operator", 6, np.float64,
          "hand on the handle as the master JR3 measured it, master base [N, N m]"),
    Field("master_wrench_displayed", 6, np.float64, "feedback wrench h_r the master displayed, master base [N, N m]"),
    # slave, slave base frame
    Field("slave_q_rad", SLAVE_JOINTS, np.float64, "measured joint positions [rad]"),
    Field("slave_q_d_rad", SLAVE_JOINTS, np.float64, "joint positions of configuration control [rad]"),
    Field("slave_current_a", SLAVE_JOINTS, np.float64, "motor current setpoints [A]"),
    Field("slave_p_tool_m", 3, np.float64, "tool point position, slave base [m]"),
    Field("slave_quat_tool", 4, np.float64, "tool orientation [w, x, y, z], slave base"),
    Field("slave_p_desired_m", 3, np.float64, "master command mapped by the clutch, slave base [m]"),
    Field("slave_quat_desired", 4, np.float64, "master command orientation mapped by the clutch [w, x, y, z]"),
    Field("slave_p_compliant_m", 3, np.float64, "compliant pose of the impedance, slave base [m]"),
    Field("slave_quat_compliant", 4, np.float64, "compliant orientation of the impedance [w, x, y, z]"),
    Field("slave_psi_rad", 1, np.float64, "elbow swivel angle [rad]"),
    Field("slave_psi_desired_rad", 1, np.float64, "desired elbow swivel angle [rad]"),
    Field("slave_wrench_measured", 6, np.float64, "tool on the environment from the JR3, slave base [N, N m]"),
    Field("slave_wrench_true", 6, np.float64, "true contact wrench, tool on the environment, slave base [N, N m]"),
    # link
    Field("link_command_age_cycles", 1, np.int32, "cycles since the slave's newest command was sent"),
    Field("link_feedback_age_cycles", 1, np.int32, "cycles since the master's newest feedback was sent"),
    Field("link_lost_command", 1, np.bool_, "no new command reached the slave this cycle"),
    Field("link_lost_feedback", 1, np.bool_, "no new feedback reached the master this cycle"),
    # environment
    Field("env_in_contact", 1, np.bool_, "the tool touches the environment"),
    Field("env_screw_turns", 1, np.float64, "screw rotation into the hole [turns]"),
)

FIELD_NAMES = frozenset(f.name for f in FIELDS)


def _fill_value(dtype) -> Any:
    return np.nan if np.issubdtype(dtype, np.floating) else 0


class CycleRecord:
    """A fixed-capacity column store of `n_cycles` cycles, one attribute per entry of FIELDS.

    The runner fills cycle k by index (`rec.t_s[k] = t`, `rec.master_q_rad[k] = q`, or `rec.put(k, ...)`)
    and calls `trim(n_run)` when it stopped early. `metadata` holds what describes the run (scenario, seed,
    config paths, period_s) as JSON-serialisable values.
    """

    def __init__(self, n_cycles: int, *, n_master_joints: int = 10, n_slave_joints: int = 7,
                 metadata: dict[str, Any] | None = None, allocate=np.empty):
        for name, value in (("n_cycles", n_cycles), ("n_master_joints", n_master_joints),
                            ("n_slave_joints", n_slave_joints)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 0:
                raise ValueError(f"CycleRecord: {name} must be an integer >= 0, got {value!r}")
        self.n_master_joints = int(n_master_joints)
        self.n_slave_joints = int(n_slave_joints)
        self.metadata: dict[str, Any] = dict(metadata or {})
        self.packed: dict[str, tuple[tuple[str, ...], np.ndarray]] = {}  # group -> (field names, block)
        # allocate(shape, dtype) -> array: where the columns live (shared memory for the two-process runner)
        self._allocate = allocate
        for f in FIELDS:
            column = allocate((int(n_cycles),) + self.row_shape(f), f.dtype)
            column[...] = _fill_value(f.dtype)
            setattr(self, f.name, column)

    def row_shape(self, f: Field) -> tuple[int, ...]:
        """Shape of one cycle's value of field `f`: () for scalars, (w,) otherwise."""
        if f.width == MASTER_JOINTS:
            return (self.n_master_joints,)
        if f.width == SLAVE_JOINTS:
            return (self.n_slave_joints,)
        return () if f.width == 1 else (int(f.width),)

    @property
    def n_cycles(self) -> int:
        return len(self.t_s)

    def __len__(self) -> int:
        return self.n_cycles

    def columns(self) -> Iterator[tuple[Field, np.ndarray]]:
        """(field, column) for every field, in FIELDS order."""
        for f in FIELDS:
            yield f, getattr(self, f.name)

    def pack(self, group: str, names: tuple[str, ...]) -> np.ndarray:
        """Lay the named float64 fields side by side in one (n_cycles, W) block, in the order of `names`, and make
        each field a view of its columns (their values are kept). Returns the block: `np.concatenate(values,
        out=block[k])` then fills all of them for cycle k, the values in the order of `names`, each flattened
        to its field's row. Kept as `packed[group]`."""
        fields = {f.name: f for f in FIELDS}
        widths = []
        for name in names:
            f = fields.get(name)
            if f is None or f.dtype is not np.float64:
                raise KeyError(f"CycleRecord.pack: {name!r} is not a float64 field")
            widths.append(int(np.prod(self.row_shape(f), dtype=np.int64)))
        block = self._allocate((self.n_cycles, sum(widths)), np.float64)
        start = 0
        for name, width in zip(names, widths):
            view = block[:, start:start + width].reshape((self.n_cycles,) + self.row_shape(fields[name]))
            view[...] = getattr(self, name)
            setattr(self, name, view)
            start += width
        self.packed[group] = (tuple(names), block)
        return block

    def put(self, k: int, **values) -> None:
        """Set fields of cycle k by name: `rec.put(k, t_s=t, slave_q_rad=q)`. Unknown names raise KeyError."""
        for name, value in values.items():
            if name not in FIELD_NAMES:
                raise KeyError(f"CycleRecord has no field {name!r}; fields are {', '.join(f.name for f in FIELDS)}")
            getattr(self, name)[k] = value

    def trim(self, n_run: int) -> CycleRecord:
        """Keep the first `n_run` cycles (views, no copy); returns self."""
        if not 0 <= n_run <= self.n_cycles:
            raise ValueError(f"CycleRecord.trim: n_run must be in [0, {self.n_cycles}], got {n_run}")
        for f, col in self.columns():
            setattr(self, f.name, col[:n_run])
        self.packed = {group: (names, block[:n_run]) for group, (names, block) in self.packed.items()}
        return self

    def first_difference(self, other: CycleRecord) -> str | None:
        """None when both records hold identical values (NaN equals NaN), else where they first differ."""
        if (self.n_cycles, self.n_master_joints, self.n_slave_joints) != (
                other.n_cycles, other.n_master_joints, other.n_slave_joints):
            return (f"shapes differ: {self.n_cycles} vs {other.n_cycles} cycles, "
                    f"{self.n_master_joints}/{self.n_slave_joints} vs "
                    f"{other.n_master_joints}/{other.n_slave_joints} master/slave joints")
        for f, a in self.columns():
            b = getattr(other, f.name)
            same = (a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f" else a == b
            if a.ndim > 1:
                same = same.all(axis=tuple(range(1, a.ndim)))
            if not same.all():
                k = int(np.flatnonzero(~same)[0])
                return f"{f.name} differs first at cycle {k}: {a[k]!r} vs {b[k]!r}"
        return None

    def equal(self, other: CycleRecord) -> bool:
        """Identical values in every column (NaN equals NaN); metadata is not compared."""
        return self.first_difference(other) is None
