"""What only a simulator knows, one row per plant period: the ground truth a run's report is judged against.

A `GroundTruthLog` has named float columns (each of a fixed width) and grows in preallocated blocks, so that
appending a row in a 1 kHz loop allocates nothing but a new block every BLOCK_ROWS rows. `save` writes one
.npz with a column per name (and `t_ns` as int64); `load` reads it back as the same dict of arrays.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

BLOCK_ROWS = 65536  # ~65 s at 1 kHz per block

# the columns of each side's log: name -> width
MASTER_TRUTH = {"scenario_t_s": 1, "hand_wrench": 6, "hand_intent_p_m": 3, "operator_psi_rad": 1}  # psi: NaN
# unless the scenario's elbow is tracked (teleop/rt/sim_hw_elbow.py)
SLAVE_TRUTH = {"wrench_true": 6, "in_contact": 1, "screw_turns": 1, "p_tool_m": 3}


class GroundTruthLog:
    """Rows of (t_ns, the columns of `widths`), appended once per plant period."""

    def __init__(self, widths: dict[str, int]):
        if not widths or any(not (isinstance(w, int) and w >= 1) for w in widths.values()):
            raise ValueError(f"widths = {widths!r}: expected one or more name: width >= 1")
        self.widths = dict(widths)
        self._slices = {}
        start = 0
        for name, w in self.widths.items():
            self._slices[name] = slice(start, start + w)
            start += w
        self.row_width = start
        self._t_blocks: list[np.ndarray] = []
        self._blocks: list[np.ndarray] = []
        self._n_in_last = BLOCK_ROWS  # no block yet
        self.rows = 0

    def append(self, t_ns: int, row: np.ndarray) -> None:
        """One row: t_ns [ns] and the concatenated columns (row_width,) in the order of `widths`."""
        if self._n_in_last == BLOCK_ROWS:
            self._t_blocks.append(np.empty(BLOCK_ROWS, dtype=np.int64))
            self._blocks.append(np.empty((BLOCK_ROWS, self.row_width)))
            self._n_in_last = 0
        k = self._n_in_last
        self._t_blocks[-1][k] = t_ns
        self._blocks[-1][k] = row
        self._n_in_last = k + 1
        self.rows += 1

    def arrays(self) -> dict[str, np.ndarray]:
        """{"t_ns": (rows,) int64, name: (rows,) or (rows, width)} of the rows so far (copies)."""
        last = self._n_in_last if self._blocks else 0
        t = np.concatenate([*self._t_blocks[:-1], self._t_blocks[-1][:last]]) if self._blocks else np.zeros(0, np.int64)
        data = (np.concatenate([*self._blocks[:-1], self._blocks[-1][:last]]) if self._blocks
                else np.zeros((0, self.row_width)))
        out = {"t_ns": t}
        for name, sl in self._slices.items():
            col = data[:, sl]
            out[name] = col[:, 0].copy() if self.widths[name] == 1 else col.copy()
        return out

    def save(self, path: Path | str) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as f:
            np.savez(f, **self.arrays())
        return path


def load(path: Path | str) -> dict[str, np.ndarray]:
    """The arrays a GroundTruthLog saved: {"t_ns": ..., name: ...}."""
    with np.load(Path(path)) as z:
        return {k: z[k] for k in z.files}
