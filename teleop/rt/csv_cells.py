"""A table's columns as CSV text, a column at a time: the bytes `csv.writer` writes for the cells `cell` gives,
without running Python code per cell for the numeric columns.

A cell is: null -> empty, a boolean -> true/false, a float -> its repr (it reads back exactly), anything else its
str. A float column (float32 widened to float64, as its Python floats are) is formatted by `float.__repr__` on
each distinct bit pattern once (the same function on the same value, so the same text; -0.0 and every NaN are bit
patterns of their own), an integer column by `int.__str__` over its Python integers, a boolean column by choosing
between two words. A column kept as a list is formatted cell by cell, its text cells quoted as `csv.writer` quotes
a field (by the writer itself). Rows are joined with "," and ended with "\r\n", the writer's default dialect.
"""

from __future__ import annotations

import csv
import io

import numpy as np

_NUMBERS = (int, float, bool)
ROWS_PER_WRITE = 65536  # rows joined into one string before it is written (bounds the memory of a long table)


def cell(value) -> str:
    """One value's CSV text, before the writer's quoting."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _quoted(text: str) -> str:
    """`text` as csv.writer writes it as one field of a row of several (quoted where it must be)."""
    out = io.StringIO()
    csv.writer(out).writerow([text, ""])
    return out.getvalue()[:-3]  # the row is `field,\r\n`


def _float_cells(values: np.ndarray) -> list[str]:
    values = np.ascontiguousarray(values, dtype=np.float64)
    distinct, inverse = np.unique(values.view(np.uint64), return_inverse=True)
    if 2 * len(distinct) > len(values):  # mostly distinct: the lookup would not pay
        return list(map(float.__repr__, values.tolist()))
    texts = np.array(list(map(float.__repr__, distinct.view(np.float64).tolist())), dtype=object)
    return texts[inverse.reshape(-1)].tolist()


def column_cells(values: np.ndarray | list) -> list[str]:
    """Every cell of one column as the text the CSV holds for it (quoted where the writer quotes)."""
    if isinstance(values, np.ndarray):
        if values.dtype.kind == "f":
            return _float_cells(values)
        if values.dtype.kind in "iu":
            return list(map(int.__str__, values.tolist()))
        if values.dtype.kind == "b":
            return np.where(values, "true", "false").tolist()
        values = values.tolist()
    quoted: dict[str, str] = {}
    out = []
    for v in values:
        if v is None or type(v) in _NUMBERS:  # digits, sign, point, exponent, nan, inf, true, false: never quoted
            out.append(cell(v))
            continue
        text = cell(v)
        field = quoted.get(text)
        if field is None:
            field = quoted[text] = _quoted(text)
        out.append(field)
    return out


def write_table(f, names: list[str], columns: list[np.ndarray | list]) -> None:
    """The header `names` and the rows of `columns` (each one value per row) to the text file `f` (opened
    with newline=""), as csv.writer(f).writerow(names) and writerows of the cells would write them."""
    csv.writer(f).writerow(names)
    n_rows = len(columns[0]) if columns else 0
    for start in range(0, n_rows, ROWS_PER_WRITE):
        block = [column_cells(c[start:start + ROWS_PER_WRITE]) for c in columns]
        f.write("\r\n".join(map(",".join, zip(*block))) + "\r\n")
