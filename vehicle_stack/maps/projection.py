"""A GNSS position onto a map's own s: the distance along the road of the nearest point of
the map's polyline (its ``lat_deg``, ``lon_deg`` columns, written by ``map build``),
along-track, not straight-line.

The map's points are put in a local tangent plane (WGS84, :func:`enu_m`); a position goes
to the nearest point of the segments between them, and its s is the segment's s
interpolated (the map's own s, its altitude included, not the plane's distance). With
continuity: given the previous fix's s, the search is first restricted to the part of the
road a car can have covered since (so a road passing near itself does not make the
position jump); only when nothing there is within ``max_cross_m`` is the whole map
searched (after a long gap). A position past the map's first or last point along the road
is off the map, however near the end point (``Projected.on_map``).

Pure: arrays in, numbers out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vehicle_stack.errors import InputError
from vehicle_stack.maps.geodesy import enu_m
from vehicle_stack.maps.grade_map import FloatArray

#: The fastest a car moves between two fixes (m/s), for the continuity window.
MAX_SPEED_MPS = 70.0
#: The continuity window is at least this wide either side of the previous s (m).
MIN_WINDOW_M = 50.0
#: A position farther than this past the map's first or last point, along the road, is
#: off the map (its s would be clamped to the end: a start there would be wrong by as much).
END_TOLERANCE_M = 1.0


@dataclass(frozen=True, slots=True)
class Projected:
    """A position on the map: its s (m), its distance off the polyline (m), and how far it
    lies past the map's first or last point along the end segment (m; 0 within the map)."""

    s_m: float
    cross_track_m: float
    beyond_end_m: float = 0.0

    def on_map(self, max_cross_m: float) -> bool:
        """Within ``max_cross_m`` of the polyline and not past its ends."""
        return self.cross_track_m <= max_cross_m and self.beyond_end_m <= END_TOLERANCE_M


class MapProjection:
    """The polyline of a map (s, latitude, longitude of its samples) and the projection of
    positions onto its s."""

    def __init__(self, s_m: npt.ArrayLike, lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike) -> None:
        s = np.asarray(s_m, dtype=float)
        lat = np.asarray(lat_deg, dtype=float)
        lon = np.asarray(lon_deg, dtype=float)
        if not (s.ndim == lat.ndim == lon.ndim == 1 and len(s) == len(lat) == len(lon)):
            raise InputError("map projection: s, latitude and longitude differ in shape")
        if len(s) < 2:
            raise InputError(f"map projection: needs at least 2 points, got {len(s)}")
        if not (np.all(np.isfinite(lat)) and np.all(np.isfinite(lon))):
            raise InputError("map projection: non-finite latitude or longitude")
        self.s_m = s
        mid = len(s) // 2
        self.lat0, self.lon0 = float(lat[mid]), float(lon[mid])
        e, n = enu_m(lat, lon, self.lat0, self.lon0)
        self._ax, self._ay = e[:-1], n[:-1]
        self._dx, self._dy = np.diff(e), np.diff(n)
        self._len2 = self._dx**2 + self._dy**2
        self._ds = np.diff(s)

    def project(
        self,
        lat_deg: float,
        lon_deg: float,
        near_s: float | None = None,
        dt_s: float = math.inf,
        max_cross_m: float = math.inf,
    ) -> Projected:
        """The nearest point of the polyline to the position. ``near_s``: the previous
        fix's s, ``dt_s`` before: first search within ``MIN_WINDOW_M + MAX_SPEED_MPS *
        dt_s`` of it; the whole map when that finds nothing within ``max_cross_m``."""
        e, n = enu_m(lat_deg, lon_deg, self.lat0, self.lon0)
        px, py = float(e), float(n)
        if near_s is not None and math.isfinite(dt_s):
            window = MIN_WINDOW_M + MAX_SPEED_MPS * max(dt_s, 0.0)
            lo = max(int(np.searchsorted(self.s_m, near_s - window)) - 1, 0)
            hi = min(int(np.searchsorted(self.s_m, near_s + window)) + 1, len(self._ds))
            if lo < hi:
                near = self._nearest(px, py, lo, hi)
                if near.on_map(max_cross_m):
                    return near
        return self._nearest(px, py, 0, len(self._ds))

    def _nearest(self, px: float, py: float, lo: int, hi: int) -> Projected:
        """The nearest point on segments lo..hi-1 (the first of equally near ones)."""
        ax, ay = self._ax[lo:hi], self._ay[lo:hi]
        dx, dy, len2 = self._dx[lo:hi], self._dy[lo:hi], self._len2[lo:hi]
        with np.errstate(invalid="ignore", divide="ignore"):
            along = np.where(len2 > 0.0, ((px - ax) * dx + (py - ay) * dy) / len2, 0.0)
        u = np.clip(along, 0.0, 1.0)
        d2: FloatArray = (ax + u * dx - px) ** 2 + (ay + u * dy - py) ** 2
        i = int(np.argmin(d2))
        k = lo + i
        beyond = 0.0
        if (k == 0 and along[i] < 0.0) or (k == len(self._ds) - 1 and along[i] > 1.0):
            beyond = float(abs(along[i] - u[i])) * math.sqrt(float(len2[i]))
        return Projected(float(self.s_m[k] + u[i] * self._ds[k]), math.sqrt(float(d2[i])), beyond)
