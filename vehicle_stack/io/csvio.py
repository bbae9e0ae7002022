"""Numeric CSV tables with a header: the file format of maps, tracks, routes, plans, cycles.

One reader for all of them, :func:`read_table`: the header is the first line that is neither
blank nor a ``#`` comment (names stripped and lower-cased), the data rows follow, blank and
comment lines skipped; each row keeps its line in the file, so that an error names the file
and the real line.  Errors raise :class:`InputError`, one line naming the file, the line and
the problem, in the wording of the kind of file (:class:`Wording`): grade maps and tracks
say ``path:line: ...`` (:data:`MAP_WORDING`), routes, plans and cycles
``path: line N: ...`` (:data:`TABLE_WORDING`), as they always have.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from vehicle_stack.errors import InputError

FloatArray = npt.NDArray[np.float64]
PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class Wording:
    """The error texts of one kind of file: :meth:`str.format` templates of ``path``,
    ``line``, ``at`` (the place, itself ``at`` formatted), ``column``, ``text`` (a cell),
    ``header`` (lower-cased) or ``header_as_written``, ``exc`` and ``reason`` (an OS error
    and its message), ``value`` and ``previous``."""

    at: str
    not_found: str
    directory: str
    not_utf8: str
    unreadable: str
    invalid: str
    empty: str
    missing_column: str
    empty_value: str
    not_a_number: str
    non_finite: str
    not_increasing: str


#: Grade maps and GPS tracks.
MAP_WORDING = Wording(
    at="{path}:{line}",
    not_found="{path}: file not found",
    directory="{path}: is a directory, not a CSV file",
    not_utf8="{path}: not a text CSV file (not UTF-8)",
    unreadable="{path}: cannot read ({reason})",
    invalid="{at}: not a valid CSV file ({exc})",
    empty="{path}: empty file (no header line)",
    missing_column="{path}: missing column {column!r} (header: {header})",
    empty_value="{at}: empty value in column {column!r}",
    not_a_number="{at}: column {column!r}: {text!r} is not a number",
    non_finite="{at}: column {column!r}: non-finite value {text}",
    not_increasing="{at}: {column} must be strictly increasing ({value} after {previous})",
)

#: Routes, plans and driving cycles.
TABLE_WORDING = Wording(
    at="{path}: line {line}",
    not_found="{path}: no such file",
    directory="{path}: cannot read as CSV: {exc}",
    not_utf8="{path}: cannot read as CSV: {exc}",
    unreadable="{path}: cannot read as CSV: {exc}",
    invalid="{at}: not a valid CSV file ({exc})",
    empty="{path}: empty file",
    missing_column="{at}: missing column {column!r} (header: {header_as_written})",
    empty_value="{at}: bad value in column {column!r}",
    not_a_number="{at}: bad value in column {column!r}",
    non_finite="{at}: non-finite value in column {column!r}",
    not_increasing="{at}: {column} does not increase",
)


@dataclass(frozen=True)
class CsvTable:
    """The rows of a CSV file under its header, each with its line in the file."""

    path: str
    wording: Wording
    header: list[str]
    header_as_written: list[str]
    header_line: int
    rows: list[list[str]]
    lines: list[int]

    def at(self, i: int) -> str:
        """Where data row ``i`` is (file and line, in the table's wording)."""
        return self.wording.at.format(path=self.path, line=self.lines[i])

    def has(self, name: str) -> bool:
        return name in self.header

    def find(self, names: Sequence[str], what: str) -> str:
        """The first of ``names`` in the header."""
        for name in names:
            if name in self.header:
                return name
        raise InputError(
            f"{self.path}: no {what} column (expected one of {', '.join(names)}; "
            f"header: {','.join(self.header)})"
        )

    def column(self, name: str, *, allow_blank: bool = False) -> FloatArray:
        """One numeric column; ``allow_blank``: empty cells read NaN, non-finite values pass."""
        return self.columns((name,), allow_blank=allow_blank)[name]

    def columns(self, names: Sequence[str], *, allow_blank: bool = False) -> dict[str, FloatArray]:
        """Numeric columns read row by row (the first bad cell in file order is reported)."""
        w = self.wording
        for name in names:
            if name not in self.header:
                at = w.at.format(path=self.path, line=self.header_line)
                raise InputError(
                    w.missing_column.format(
                        path=self.path,
                        at=at,
                        column=name,
                        header=",".join(self.header),
                        header_as_written=",".join(self.header_as_written),
                    )
                )
        index = [self.header.index(name) for name in names]
        out = np.empty((len(names), len(self.rows)))
        for i, row in enumerate(self.rows):
            for k, (name, j) in enumerate(zip(names, index, strict=True)):
                text = row[j].strip() if j < len(row) else ""
                if not text:
                    if allow_blank:
                        out[k, i] = np.nan
                        continue
                    raise InputError(w.empty_value.format(at=self.at(i), column=name))
                try:
                    value = float(text)
                except ValueError:
                    raise InputError(
                        w.not_a_number.format(at=self.at(i), column=name, text=text)
                    ) from None
                if not allow_blank and not math.isfinite(value):
                    raise InputError(w.non_finite.format(at=self.at(i), column=name, text=text))
                out[k, i] = value
        return {name: out[k] for k, name in enumerate(names)}

    def select(
        self, required: Sequence[str], optional: Sequence[str] = ()
    ) -> dict[str, FloatArray]:
        """The ``required`` columns and those of ``optional`` the file has; no data row is an
        error."""
        present = [name for name in optional if name in self.header]
        cols = self.columns((*required, *present))
        if not self.rows:
            raise InputError(f"{self.path}: no data rows")
        return cols

    def check_increasing(self, values: FloatArray, column: str) -> None:
        """``values`` (a column, one per data row) strictly increasing, else an error naming
        the line of the first one that is not."""
        bad = np.flatnonzero(np.diff(values) <= 0.0)
        if bad.size:
            i = int(bad[0]) + 1
            raise InputError(
                self.wording.not_increasing.format(
                    at=self.at(i),
                    column=column,
                    value=float(values[i]),
                    previous=float(values[i - 1]),
                )
            )


def read_table(path: PathLike, wording: Wording) -> CsvTable:
    """Read a CSV file (UTF-8, an optional byte-order mark) into a :class:`CsvTable`."""
    name = str(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            header: list[str] | None = None
            header_line = 0
            rows: list[list[str]] = []
            lines: list[int] = []
            for row in reader:
                if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
                    continue
                if header is None:
                    header = [c.strip() for c in row]
                    header_line = reader.line_num
                    continue
                rows.append(row)
                lines.append(reader.line_num)
    except FileNotFoundError:
        raise InputError(wording.not_found.format(path=name)) from None
    except IsADirectoryError as exc:
        raise InputError(wording.directory.format(path=name, exc=exc)) from None
    except UnicodeDecodeError as exc:
        raise InputError(wording.not_utf8.format(path=name, exc=exc)) from None
    except csv.Error as exc:
        at = wording.at.format(path=name, line=reader.line_num)
        raise InputError(wording.invalid.format(at=at, exc=exc)) from None
    except OSError as exc:
        reason = exc.strerror or exc
        raise InputError(wording.unreadable.format(path=name, exc=exc, reason=reason)) from None
    if header is None:
        raise InputError(wording.empty.format(path=name))
    return CsvTable(name, wording, [c.lower() for c in header], header, header_line, rows, lines)


def read_columns(
    path: PathLike, required: tuple[str, ...], optional: tuple[str, ...] = ()
) -> dict[str, FloatArray]:
    """Named numeric columns of a table (routes, plans, cycles); errors name file and line."""
    return read_table(path, TABLE_WORDING).select(required, optional)


def write_columns(path: PathLike, columns: dict[str, npt.ArrayLike], fmt: dict[str, str]) -> None:
    """Write a header line, then one row per sample, each column in its format (default
    ``.6f``)."""
    arrays = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
    names = list(arrays)
    with Path(path).open("w", newline="") as f:
        f.write(",".join(names) + "\n")
        for row in zip(*(arrays[n] for n in names), strict=True):
            f.write(",".join(format(x, fmt.get(n, ".6f")) for n, x in zip(names, row, strict=True)))
            f.write("\n")
