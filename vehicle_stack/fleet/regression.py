"""Regression against a baseline table, like openpilot's process replay: each drive's row
compared with the baseline's, field by field, under the tolerance table below.

TOLERANCES, first matching pattern wins (fnmatch on the column name):

=================================  ======================  ==================================
column                             tolerance               why
=================================  ======================  ==================================
commands_sha256                    exact                   the commands sent, bit for bit
ok, error                          exact                   a drive that starts failing
frames*, records_skipped, ...      exact (counts)          what the stack took and refused
ekf.*_m, dead_reckoning.*_m        0.01 m + 1e-6 relative  position errors
ekf.within_2sigma                  0.01                    consistency of the EKF's sigma
control.energy_kwh                 1e-6 kWh + 1e-4 rel.    traction energy of the commands
duration_s                         1e-6 s                  the log's span
timings, worker, memory, paths     not compared            machine- and moment-dependent
anything else numeric              1e-9 relative           new figures: near-exact
=================================  ======================  ==================================
"""

from __future__ import annotations

import fnmatch
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vehicle_stack.errors import InputError
from vehicle_stack.fleet.table import COUNT_PREFIXES, VOLATILE

EXACT = "exact"
IGNORE = "ignore"
# (pattern, tolerance): EXACT, IGNORE or (absolute, relative)
TOLERANCES: tuple[tuple[str, str | tuple[float, float]], ...] = (
    ("commands_sha256", EXACT),
    ("ok", EXACT),
    ("error", EXACT),
    *((c, IGNORE) for c in VOLATILE),
    ("log", IGNORE),
    ("inputs.*", IGNORE),
    ("ekf.within_2sigma", (0.01, 0.0)),
    ("ekf.*_m", (0.01, 1e-6)),
    ("dead_reckoning.*_m", (0.01, 1e-6)),
    ("control.energy_kwh", (1e-6, 1e-4)),
    ("duration_s", (1e-6, 0.0)),
)
DEFAULT_TOLERANCE = (0.0, 1e-9)


@dataclass(frozen=True)
class Difference:
    drive: str
    field: str
    baseline: Any
    now: Any


def tolerance(column: str) -> str | tuple[float, float]:
    for pattern, tol in TOLERANCES:
        if fnmatch.fnmatchcase(column, pattern):
            return tol
    return DEFAULT_TOLERANCE


def _differs(column: str, old: Any, new: Any) -> bool:
    tol = tolerance(column)
    if tol == IGNORE:
        return False
    numbers = (int, float)
    if isinstance(old, bool) or isinstance(new, bool) or isinstance(tol, str):
        return bool(old != new)
    if isinstance(old, numbers) and isinstance(new, numbers):
        if math.isnan(old) and math.isnan(new):
            return False
        absolute, relative = tol
        return abs(new - old) > absolute + relative * abs(old)
    return bool(old != new)


def _get(row: dict[str, Any], column: str) -> Any:
    """A count a replayed drive's table lacks (no such reason in that run) is 0."""
    value = row.get(column)
    if value is None and row.get("ok") and column.startswith(COUNT_PREFIXES):
        return 0
    return value


def compare(baseline: Sequence[dict[str, Any]], now: Sequence[dict[str, Any]]) -> list[Difference]:
    """Every difference beyond tolerance; a baseline drive missing now is one
    (field ``drive``); a drive new since the baseline is not (nothing to compare)."""
    base = {str(r["drive"]): r for r in baseline}
    current = {str(r["drive"]): r for r in now}
    diffs: list[Difference] = []
    for name, old in sorted(base.items()):
        new = current.get(name)
        if new is None:
            diffs.append(Difference(name, "drive", name, None))
            continue
        for column in sorted(set(old) | set(new)):
            before, after = _get(old, column), _get(new, column)
            if _differs(column, before, after):
                diffs.append(Difference(name, column, before, after))
    return diffs


def reference_diffs(
    references: dict[str, Path], rows: Sequence[dict[str, Any]]
) -> list[Difference]:
    """Drives whose CSV row names a ``reference`` (a ``replay --json`` output, e.g. of a
    pinned commit): its ``commands_sha256`` must be the drive's now (field
    ``reference.commands_sha256``); an unreadable reference is InputError."""
    by_name = {str(r["drive"]): r for r in rows}
    diffs = []
    for name, path in sorted(references.items()):
        try:
            expected = json.loads(path.read_text()).get("commands_sha256")
        except (OSError, json.JSONDecodeError, AttributeError) as exc:
            raise InputError(f"{path}: unreadable reference replay JSON: {exc}") from None
        row = by_name.get(name)
        now = row.get("commands_sha256") if row is not None else None
        if now != expected:
            diffs.append(Difference(name, "reference.commands_sha256", expected, now))
    return diffs


def diff_table(diffs: Sequence[Difference]) -> str:
    """drive, field, baseline, now: aligned text columns."""
    lines = [("drive", "field", "baseline", "now")]
    lines += [(d.drive, d.field, str(d.baseline), str(d.now)) for d in diffs]
    widths = [max(len(line[i]) for line in lines) for i in range(4)]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip() for line in lines
    )
