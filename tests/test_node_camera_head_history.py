"""The slave node's camera-head history (rt/node_camera_head.py): a ring of the last n cycles that gives them
back oldest first on a uniform time axis, whatever the number of cycles pushed."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.rt.node_camera_head import _History

PERIOD_NS = 1_000_000


def _push(h: _History, k: int) -> None:
    v = np.array([k, 10 * k, 100 * k], dtype=float)
    h.push(5_000_000_000 + k * PERIOD_NS, v, -v, 2 * v, 3 * v, float(k), k % 2 == 0, k % 3 == 0)


@pytest.mark.parametrize("pushed", [2, 5, 7, 10, 23])
def test_the_history_gives_the_last_n_cycles_oldest_first(pushed):
    n = 5
    h = _History(n)
    for k in range(pushed):
        _push(h, k)
    t_s, head, camera, target, velocity, error, following, enabled = h.ordered()
    ks = np.arange(max(0, pushed - n), pushed)
    np.testing.assert_array_equal(error, ks)
    np.testing.assert_array_equal(head[:, 1], 10 * ks)
    np.testing.assert_array_equal(camera, -head)
    np.testing.assert_array_equal(target, 2 * head)
    np.testing.assert_array_equal(velocity, 3 * head)
    np.testing.assert_array_equal(following, ks % 2 == 0)
    np.testing.assert_array_equal(enabled, ks % 3 == 0)
    np.testing.assert_allclose(t_s, np.arange(len(ks)) * PERIOD_NS * 1e-9)


def test_the_history_has_no_figures_under_two_cycles():
    h = _History(5)
    assert h.ordered() is None
    _push(h, 0)
    assert h.ordered() is None
