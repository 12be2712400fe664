"""Elementwise operations on the small vectors of the 1 kHz loops, at the cost of one ufunc call.

`clip(x, lo, hi[, out])` is numpy's clip ufunc: the same result as np.clip(x, lo, hi) (NaN stays NaN), without
np.clip's Python-level argument handling, which costs four times the arithmetic on a 7-vector. For matrix
products of such vectors prefer `a.dot(b)` to `a @ b` (half the call overhead).
`count_nonzero(x)` is numpy's C function behind np.count_nonzero(x) (no axis): the same count, without the
array-function dispatch and the Python wrapper, which cost six times the count of a 7-vector.
"""

from __future__ import annotations

try:
    from numpy._core.multiarray import count_nonzero
    from numpy._core.umath import clip
except ImportError:  # numpy < 2
    from numpy.core.multiarray import count_nonzero
    from numpy.core.umath import clip

__all__ = ["clip", "count_nonzero"]
