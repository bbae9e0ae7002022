"""Recorded GPS tracks (GPX, or CSV with latitude, longitude and altitude): the builder's
input (:mod:`vehicle_stack.maps.builder`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vehicle_stack.errors import InputError
from vehicle_stack.io.csvio import MAP_WORDING, FloatArray, PathLike, read_table
from vehicle_stack.io.gpx_files import is_gpx, read_gpx_points

__all__ = ["is_gpx", "load_track"]

_LAT_NAMES = ("lat", "latitude", "lat_deg")
_LON_NAMES = ("lon", "lng", "long", "longitude", "lon_deg")
_ALT_NAMES = ("ele", "alt", "altitude", "ele_m", "elevation", "altitude_m", "alt_m")


def load_track(path: PathLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Read latitude, longitude (degrees) and altitude (m) of a GPX or CSV track.

    GPX (1.0 or 1.1, read by gpxpy: time zones and extensions are understood, and not
    used): all ``trkpt`` of all ``trk``/``trkseg`` in file order;
    when the file has no track point, the ``rtept`` of its routes (a file with both is taken to
    hold a recorded track plus a planned route of the same trip, so only the track is used).
    Waypoints are ignored.  A point without ``<ele>`` gets NaN altitude
    (``map_from_track`` drops it).

    CSV: columns found by header name, case-insensitive: ``lat``/``latitude``,
    ``lon``/``lng``/``longitude`` and ``ele``/``alt``/``altitude``/``ele_m`` (or
    ``elevation``/``altitude_m``/``alt_m``).  Empty fields read as NaN.

    Files ending in anything but ``.gpx``/``.csv`` are sniffed (``<`` first means GPX).
    """
    p = Path(path)
    if is_gpx(p):
        lat, lon, alt = _load_gpx(p)
    else:
        table = read_table(p, MAP_WORDING)
        lat = table.column(table.find(_LAT_NAMES, "latitude"), allow_blank=True)
        lon = table.column(table.find(_LON_NAMES, "longitude"), allow_blank=True)
        alt = table.column(table.find(_ALT_NAMES, "altitude"), allow_blank=True)
    if len(lat) == 0:
        raise InputError(f"{path}: no track points")
    if not np.any(np.isfinite(alt)):
        raise InputError(f"{path}: no track point has an elevation")
    return lat, lon, alt


def _load_gpx(path: Path) -> tuple[FloatArray, FloatArray, FloatArray]:
    points = read_gpx_points(path)
    lat = np.array([p.latitude for p in points], dtype=float)
    lon = np.array([p.longitude for p in points], dtype=float)
    alt = np.array([np.nan if p.elevation is None else p.elevation for p in points], dtype=float)
    return lat, lon, alt
