"""Python floats out of small arrays, for the hot paths that do their arithmetic on scalars.

Arithmetic on Python floats is several times cheaper than on numpy scalars, and one `tolist()` converts a
whole small array at once. Sequences (tuples, lists) are passed through as they are.
"""

from __future__ import annotations


def floats(a):
    """a.tolist() for an ndarray, a itself for any other sequence (a try costs less than an isinstance test)."""
    try:
        return a.tolist()
    except AttributeError:
        return a
