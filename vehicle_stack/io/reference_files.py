"""Position reference files (``--reference TRACK``): a GPX with times, or a CSV with
``t_s`` and either ``s_m`` or ``lat_deg,lon_deg`` (``alt_m`` optional, not used).

Evaluation only: a reference is never an input of the estimator (docs/reference.md). Its
times are on the log's clock (the frames' own timestamps, epoch seconds for candump, BLF
and MF4 logs); ``--reference-offset`` shifts them (``stack/evaluation.py``). Bad files
raise :class:`InputError`, one line naming the file and the problem: no times, times going
back, a missing position column, no data.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vehicle_stack.errors import InputError, require_positive
from vehicle_stack.io.csvio import MAP_WORDING, FloatArray, PathLike, read_table
from vehicle_stack.io.gpx_files import is_gpx, read_gpx_points

_LAT_NAMES = ("lat_deg", "lat", "latitude")
_LON_NAMES = ("lon_deg", "lon", "lng", "longitude")


@dataclass(frozen=True)
class ReferenceConfig:
    """``[reference]`` of the config: which fixes of a position reference count."""

    max_accuracy_m: float = 10.0  # fixes whose accuracy (the bus's) is worse are dropped
    max_cross_track_m: float = 30.0  # fixes farther off the map's polyline are dropped

    def __post_init__(self) -> None:
        require_positive(self, "max_accuracy_m", "max_cross_track_m")


@dataclass(frozen=True, eq=False)
class ReferenceTrack:
    """A reference read from a file: times ``t_s`` on the log's clock (non-decreasing) and
    either the distance along the map ``s_m`` or the position ``lat_deg``, ``lon_deg`` (NaN:
    a fix without a position, dropped as invalid). ``untimed``: GPX points without a time,
    left out."""

    source: str
    t_s: FloatArray
    s_m: FloatArray | None = None
    lat_deg: FloatArray | None = None
    lon_deg: FloatArray | None = None
    untimed: int = 0

    @property
    def positions(self) -> bool:
        """Latitude/longitude (projected onto the map), not s."""
        return self.lat_deg is not None


def load_reference_track(path: PathLike) -> ReferenceTrack:
    """Read a GPX (its points with a ``<time>``) or a CSV reference."""
    p = Path(path)
    return _load_gpx(p) if is_gpx(p) else _load_csv(p)


def _first_back(t: FloatArray) -> int | None:
    """The first time before its predecessor (None: non-decreasing)."""
    bad = np.flatnonzero(np.diff(t) < 0.0)
    return int(bad[0]) + 1 if bad.size else None


def _load_csv(path: Path) -> ReferenceTrack:
    table = read_table(path, MAP_WORDING)
    if not table.has("t_s"):
        raise InputError(f"{path}: no times (no t_s column; header: {','.join(table.header)})")
    if not table.rows:
        raise InputError(f"{path}: no data rows")
    t = table.column("t_s")
    i = _first_back(t)
    if i is not None:
        raise InputError(
            f"{table.at(i)}: non-monotonic times (t_s {float(t[i])!r} after {float(t[i - 1])!r})"
        )
    if table.has("s_m"):
        return ReferenceTrack(str(path), t, s_m=table.column("s_m", allow_blank=True))
    try:
        lat = table.find(_LAT_NAMES, "latitude")
        lon = table.find(_LON_NAMES, "longitude")
    except InputError:
        raise InputError(
            f"{path}: no position: a reference needs s_m or lat_deg,lon_deg columns "
            f"(header: {','.join(table.header)})"
        ) from None
    return ReferenceTrack(
        str(path),
        t,
        lat_deg=table.column(lat, allow_blank=True),
        lon_deg=table.column(lon, allow_blank=True),
    )


def _load_gpx(path: Path) -> ReferenceTrack:
    points = read_gpx_points(path)
    if not points:
        raise InputError(f"{path}: no track points")
    timed = [p for p in points if p.time is not None]
    if not timed:
        raise InputError(f"{path}: no times (no point has a <time>)")
    t = np.array([_epoch_s(p.time) for p in timed if p.time is not None], dtype=float)
    i = _first_back(t)
    if i is not None:
        raise InputError(
            f"{path}: non-monotonic times (timed point {i + 1} at {timed[i].time} after "
            f"{timed[i - 1].time})"
        )
    return ReferenceTrack(
        str(path),
        t,
        lat_deg=np.array([p.latitude for p in timed], dtype=float),
        lon_deg=np.array([p.longitude for p in timed], dtype=float),
        untimed=len(points) - len(timed),
    )


def _epoch_s(t: dt.datetime) -> float:
    """Seconds since the Unix epoch (a time without a zone is UTC, as GPX's)."""
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    return t.timestamp()
