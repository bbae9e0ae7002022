"""Grade map files: the CSV ``s_m,altitude_m,grade`` of a :class:`GradeMap` p(s), with
``lat_deg,lon_deg`` when the map was built from a GPS track (where its samples are: what a
GNSS reference is projected onto)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from vehicle_stack.errors import InputError
from vehicle_stack.io.csvio import MAP_WORDING, PathLike, read_table, write_columns
from vehicle_stack.maps.grade_map import GradeMap


def load_grade_map(path: PathLike) -> GradeMap:
    """Read a map written by :func:`save_grade_map` (or any CSV with these columns).

    Columns are found by header name (case-insensitive, any order, extra columns
    ignored): ``s_m`` and ``altitude_m`` are required; ``grade`` is optional and computed
    from the altitude by :func:`numpy.gradient` over ``s_m`` when absent; ``lat_deg`` and
    ``lon_deg`` are optional (both or neither: the samples' positions).  ``s_m`` may be
    non-uniform but must be strictly increasing.  Blank lines and lines starting with
    ``#`` are skipped.  Errors raise :class:`InputError` naming the file and the line.
    """
    table = read_table(path, MAP_WORDING)
    s = table.column("s_m")
    z = table.column("altitude_m")
    if len(s) < 2:
        raise InputError(f"{path}: needs at least 2 data rows, got {len(s)}")
    table.check_increasing(s, "s_m")
    if table.has("grade"):
        p = table.column("grade")
        bad = np.flatnonzero(np.abs(p) >= 1.0)
        if bad.size:
            i = int(bad[0])
            raise InputError(
                f"{table.at(i)}: |grade| must be < 1 (sine of the slope), got {p[i]!r}"
            )
    else:
        p = np.gradient(z, s)
    lat = lon = None
    if table.has("lat_deg") or table.has("lon_deg"):
        lat, lon = table.column("lat_deg"), table.column("lon_deg")
    try:
        return GradeMap(s, z, p, lat, lon)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def save_grade_map(path: PathLike, grade_map: GradeMap) -> None:
    """Write ``s_m,altitude_m,grade`` (header line, then ``.4f,.4f,.8f`` rows; ``s_m`` in
    full, ``.17g``, when samples closer than 0.1 mm would otherwise print alike), and
    ``lat_deg,lon_deg`` (``.8f``, a millimetre) when the map has them."""
    s_fmt = ".4f"
    if np.any(np.diff(np.round(grade_map.s_m, 4)) <= 0.0):
        s_fmt = ".17g"  # samples closer than 0.1 mm: keep them distinct
    columns: dict[str, npt.ArrayLike] = {
        "s_m": grade_map.s_m,
        "altitude_m": grade_map.altitude_m,
        "grade": grade_map.grade,
    }
    if grade_map.lat_deg is not None and grade_map.lon_deg is not None:
        columns["lat_deg"], columns["lon_deg"] = grade_map.lat_deg, grade_map.lon_deg
    fmt = {"s_m": s_fmt, "altitude_m": ".4f", "grade": ".8f", "lat_deg": ".8f", "lon_deg": ".8f"}
    try:
        write_columns(path, columns, fmt)
    except OSError as exc:
        raise InputError(f"{path}: cannot write grade map ({exc.strerror or exc})") from None
