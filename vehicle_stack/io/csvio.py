"""Numeric CSV tables with a header: the file format of maps, routes and plans."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt

from vehicle_stack.errors import InputError


def read_columns(
    path: Path, required: tuple[str, ...], optional: tuple[str, ...] = ()
) -> dict[str, npt.NDArray[np.float64]]:
    """Read named numeric columns; errors name the file and the line."""
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read as CSV: {exc}") from None
    if not rows:
        raise InputError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(
            f"{path}: line 1: missing column {missing[0]!r} (header: {','.join(header)})"
        )
    wanted = [c for c in (*required, *optional) if c in header]
    idx = {c: header.index(c) for c in wanted}
    out: dict[str, list[float]] = {c: [] for c in wanted}
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        for c, i in idx.items():
            try:
                value = float(row[i])
            except (IndexError, ValueError):
                raise InputError(f"{path}: line {lineno}: bad value in column {c!r}") from None
            if not math.isfinite(value):
                raise InputError(f"{path}: line {lineno}: non-finite value in column {c!r}")
            out[c].append(value)
    if not out[required[0]]:
        raise InputError(f"{path}: no data rows")
    return {c: np.asarray(v, dtype=float) for c, v in out.items()}


def check_increasing(path: Path, s: npt.NDArray[np.float64], name: str = "s_m") -> None:
    bad = np.flatnonzero(np.diff(s) <= 0)
    if bad.size:
        raise InputError(f"{path}: line {bad[0] + 3}: {name} does not increase")


def write_columns(path: Path, columns: dict[str, npt.ArrayLike], fmt: dict[str, str]) -> None:
    arrays = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
    names = list(arrays)
    with path.open("w", newline="") as f:
        f.write(",".join(names) + "\n")
        for row in zip(*(arrays[n] for n in names), strict=True):
            f.write(",".join(format(x, fmt.get(n, ".6f")) for n, x in zip(names, row, strict=True)))
            f.write("\n")
