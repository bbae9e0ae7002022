"""Building a grade map p(s) from a recorded track or an altitude profile.

Real tracks carry GPS artefacts that would otherwise become grade: :func:`map_from_track`
drops invalid points and corrupt coordinates, merges standstills, follows a held altitude
and rejects altitude outliers, and says what it did (:class:`TrackReport`);
:func:`map_from_altitude` resamples and smooths an along-road profile.  :func:`build_map` and
:func:`build_map_report` do either from a file (:mod:`vehicle_stack.maps.tracks`,
:mod:`vehicle_stack.io.map_files`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy.signal import savgol_filter

from vehicle_stack.errors import InputError
from vehicle_stack.io.csvio import MAP_WORDING, PathLike, read_table
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.maps.geodesy import geodesic_m, haversine_m
from vehicle_stack.maps.grade_map import FloatArray, GradeMap
from vehicle_stack.maps.repairs import (
    ALTITUDE_TOLERANCE_M,
    MAX_ABS_GRADE,
    consistent_readings,
    is_held,
    keep_moving,
    places,
    position_spikes,
)
from vehicle_stack.maps.tracks import is_gpx, load_track

#: The horizontal distance of a track: ``"wgs84"`` (the ellipsoid's geodesic, the default) or
#: ``"sphere"`` (the haversine on the mean sphere, how the bundled maps were built).
DISTANCES = ("wgs84", "sphere")
#: Track points closer than this to the last kept point are dropped (repeated fixes).
MIN_POINT_SPACING_M = 0.5
#: A standing car reports a cloud of positions this wide (GPS jitter), see :func:`map_from_track`.
STANDSTILL_RADIUS_M = 5.0


def map_from_altitude(
    s_m: npt.ArrayLike,
    altitude_m: npt.ArrayLike,
    *,
    spacing_m: float = 5.0,
    smoothing_m: float = 50.0,
) -> GradeMap:
    """Build a map from an altitude profile over distance *along the road* ``s_m``.

    (If your distance is horizontal, convert it to along-road distance first, or use
    :func:`map_from_track`.)

    1. The samples are sorted by ``s``; samples sharing the same ``s`` are averaged.
    2. The altitude is resampled by linear interpolation on a uniform grid
       ``s_0 + k * spacing_m`` (the trailing remainder shorter than ``spacing_m`` is
       dropped; a profile shorter than ``spacing_m`` keeps its two end points).  Gaps in
       the data (e.g. GPS dropouts) are bridged linearly.
    3. The altitude is smoothed with a Savitzky-Golay filter (polynomial order 2, window
       ``smoothing_m / spacing_m`` samples rounded to an odd number, ``mode="interp"`` so
       the ends are fitted rather than padded).  A local quadratic keeps crests and sags
       (vertical curves of a road are parabolas) while removing the GPS altitude noise,
       which a moving average of the same width would flatten.  Windows shorter than 3
       samples disable the smoothing; windows longer than the profile are shortened.
    4. ``grade = d altitude / d s`` by central differences (:func:`numpy.gradient`) of the
       smoothed altitude, clipped to ``|grade| <= 0.3`` (steeper values are artefacts).
    """
    s, z = _finite_profile(s_m, altitude_m, "from_altitude")
    grid, z_smooth = _smooth_profile(s, z, spacing_m, smoothing_m)
    grade = np.clip(np.gradient(z_smooth, grid), -MAX_ABS_GRADE, MAX_ABS_GRADE)
    return GradeMap(grid, z_smooth, grade)


@dataclass(frozen=True)
class TrackReport:
    """What :func:`map_from_track` did with the points of a track.

    Every dropped or rejected point is counted here (nothing is discarded silently):

    - ``points``: points given;
    - ``invalid_points``: dropped for a missing (non-finite) or out-of-range latitude,
      longitude or altitude;
    - ``position_outliers``: dropped as corrupt coordinates (fixes isolated by jumps no car
      makes: out and back, or at the start or the end of the track);
    - ``kept_points``: the points the distance runs through (the others repeat a fix or
      jitter at a standstill);
    - ``standstills``: places (a standstill's cloud of positions, or one repeated fix) whose
      disagreeing altitudes were merged into their median;
    - ``held_altitude``: whether the altitude was taken as held, given or detected;
    - ``altitude_readings``: the altitude readings (one per kept point, or with a held
      altitude one per run of points repeating a value), of which
    - ``altitude_outliers`` were rejected as physically inconsistent with the others.
    """

    points: int
    invalid_points: int
    position_outliers: int
    kept_points: int
    standstills: int
    held_altitude: bool
    altitude_readings: int
    altitude_outliers: int


def map_from_track(
    lat_deg: npt.ArrayLike,
    lon_deg: npt.ArrayLike,
    altitude_m: npt.ArrayLike,
    *,
    spacing_m: float = 5.0,
    smoothing_m: float = 50.0,
    standstill_m: float = STANDSTILL_RADIUS_M,
    held_altitude: bool | None = None,
    distance: str = "wgs84",
) -> tuple[GradeMap, TrackReport]:
    """Build a map from a GPS track (WGS84 latitude/longitude in degrees, altitude in m) and
    report what was dropped or rejected (:class:`TrackReport`).

    Real tracks carry GPS artefacts that would otherwise become grade.  Each step below
    changes nothing on a track without them (the bundled Omaha road builds byte for byte as
    before these steps existed):

    1. Points with a non-finite or out-of-range latitude/longitude/altitude are dropped.
    2. Corrupt coordinates are dropped: with ``d`` the typical step (the median distance
       between consecutive fixes), a jump longer than :data:`POSITION_SPIKE_STEPS` times
       the ``m * d`` a car covers while ``m`` fixes go by is not driven.  A run of ``m``
       fixes that jumps out and comes back (the fixes before and after it close to each
       other), or a prefix or suffix of ``m`` fixes (fewer than the rest) cut off by such a
       jump, is corrupt (a latitude at 0 for a few fixes, a first fix at 0,0).  A GPS
       dropout (a long jump that does not come back) is kept.  See
       :func:`position_spikes`.
    3. Points closer than 0.5 m (haversine) to the last kept point are dropped (repeated
       fixes add no distance).
    4. Standstills: a run of kept points within ``standstill_m`` of its first one (the cloud
       of positions a standing car reports) whose altitudes spread more than the road could
       rise across it (``0.3 * its width + ALTITUDE_TOLERANCE_M``) is the altitude drifting
       while the car stands.  It becomes one point, its first, whose altitude is the median
       of all its points: the drift is neither put on the few metres of jitter nor weighted
       by the time spent standing.  Within the tolerance, points are left as they are.
       ``standstill_m=0`` still merges one fix's disagreeing repeats.
    5. The horizontal distance ``h`` is the cumulated geodesic distance on the WGS84
       ellipsoid (:func:`geodesic_m`) between consecutive remaining points.  The mean sphere
       (``distance="sphere"``, radius 6371008.8 m) is 0.2 % off, changing with the heading
       (+0.18 % north-south, -0.24 % east-west at 37.7 deg N): a tire's scale error; it is
       kept only to rebuild the bundled maps, which were built with it.  (The tolerances of
       steps 2-4, fractions of metres to metres, stay on the sphere.)
    6. Altitude readings: the altitude of each remaining point; or, with a *held* altitude,
       each run of points repeating one value is one reading, located where the value
       appears.  A receiver that holds its altitude between rare fixes (or quantizes it to
       whole metres) repeats one value over hundreds of metres and then jumps: following the
       staircase puts the whole jump on the last few metres, while the readings where the
       value changes, joined linearly, do not.  ``held_altitude=None`` detects it: at least
       :data:`HELD_REPEAT_SHARE` of the steps between kept points repeat the altitude.
    7. Altitude outliers: the largest set of readings that a road can join is kept, the
       others are rejected and counted.  Two consecutive kept readings must be within
       ``|dz| <= 0.3 * dh + ALTITUDE_TOLERANCE_M`` (0.3: the grade clip of
       :func:`map_from_altitude`), ``dh`` from the last point of the first (a held
       value is taken as valid over its run) to the first point of the second.  Nothing is
       tuned to a receiver: the -111 m "no fix" altitude of some, or a reading tens of
       metres off its neighbours, cannot be joined to them by any road.  Readings repeating
       one value are kept or rejected together.  A break no road joins may be kept as an
       offset (two recordings joined at different levels) when rejecting either side would
       cost more than ``OFFSET_COST`` readings, but not when the readings after it return
       to the level before an earlier break: a "no fix" run of any length that comes back
       is rejected (see :func:`consistent_readings`).  (A run whose readings vary is not
       one unit: a road can ramp down to it and back at 0.3, and a long one is kept when
       the ramps reject fewer readings; a run at the start or the end of the track does not
       come back, and is kept as an offset, or by a ramp, when rejecting it costs more.)
       (A receiver that held its altitude over many fixes metres apart and then jumped
       farther than a road climbs in one step would lose every other held value, counted
       as outliers.)
    8. The readings are smoothed over ``h`` as in :func:`map_from_altitude`, and the
       along-road distance is ``s = cumsum(sqrt(dh**2 + dz**2))`` with ``dz`` taken from the
       *smoothed* altitude, so that GPS altitude noise does not inflate ``s``.
    9. :func:`map_from_altitude` is applied to the readings over ``s`` (one smoothing
       of the final profile; step 8's smoothing only serves to measure ``s``).

    10. Each map sample gets the position of the track at its s (latitude and longitude
        interpolated linearly between the points the distance runs through): the polyline a
        GNSS reference is projected onto (:mod:`vehicle_stack.maps.projection`).

    Timestamps are not used (a grade map needs none).  ``s = 0`` is the first kept point;
    the map starts at the first kept reading.  Raises :class:`InputError` when fewer than 2
    points, or 2 places with a consistent altitude, remain.
    """
    lat, lon, alt = _float_arrays(("lat_deg", lat_deg), ("lon_deg", lon_deg), ("alt", altitude_m))
    if not len(lat) == len(lon) == len(alt):
        raise InputError(
            f"from_track: lat, lon and altitude differ in length ({len(lat)}, {len(lon)}, "
            f"{len(alt)})"
        )
    if not (math.isfinite(standstill_m) and standstill_m >= 0.0):
        raise InputError(f"standstill_m must be a number >= 0, got {standstill_m!r}")
    if distance not in DISTANCES:
        raise InputError(f"distance must be one of {', '.join(DISTANCES)}, got {distance!r}")
    n_points = len(lat)
    with np.errstate(invalid="ignore"):
        ok = (
            np.isfinite(lat)
            & np.isfinite(lon)
            & np.isfinite(alt)
            & (np.abs(lat) <= 90.0)
            & (np.abs(lon) <= 180.0)
        )
    lat, lon, alt = lat[ok], lon[ok], alt[ok]
    if len(lat) < 2:
        raise InputError(
            f"from_track: needs at least 2 points with latitude, longitude and altitude, "
            f"got {len(lat)}"
        )
    spike = position_spikes(lat, lon)
    lat, lon, alt = lat[~spike], lon[~spike], alt[~spike]
    keep = keep_moving(np.radians(lat), np.radians(lon), MIN_POINT_SPACING_M)
    if np.count_nonzero(keep) < 2:
        raise InputError(
            f"from_track: all points lie within {MIN_POINT_SPACING_M} m of the first one"
        )
    point = np.cumsum(keep) - 1  # the kept point of each point
    held = is_held(point, alt) if held_altitude is None else bool(held_altitude)
    lat_k, lon_k = lat[keep], lon[keep]
    place = places(lat_k, lon_k, point, alt, standstill_m)
    merged = place.merged[place.of_point[point]]  # per point: in a merged standstill
    value = np.where(merged, place.median[place.of_point[point]], alt)
    # the points the distance runs through: a merged standstill is its first point
    used = ~place.merged[place.of_point] | (np.diff(place.of_point, prepend=-1) > 0)
    used_of = (np.cumsum(used) - 1)[point]  # per point: its used point
    lat_u, lon_u = lat_k[used], lon_k[used]
    along = geodesic_m if distance == "wgs84" else haversine_m
    dh = along(lat_u[:-1], lon_u[:-1], lat_u[1:], lon_u[1:])
    h = np.concatenate(([0.0], np.cumsum(dh)))
    # readings: runs of points, one per used point, or with a held altitude one per value
    new_run = np.diff(value if held else used_of, prepend=np.nan) != 0
    first = np.flatnonzero(new_run)
    last = np.append(first[1:], len(value)) - 1
    consistent = consistent_readings(h[used_of[first]], h[used_of[last]], value[first])
    report = TrackReport(
        points=n_points,
        invalid_points=int(n_points - np.count_nonzero(ok)),
        position_outliers=int(np.count_nonzero(spike)),
        kept_points=len(h),
        standstills=int(np.count_nonzero(place.merged)),
        held_altitude=held,
        altitude_readings=len(first),
        altitude_outliers=int(np.count_nonzero(~consistent)),
    )
    at = first[consistent]
    if held:  # a held value lasts to the track's end
        at = np.append(at, last[consistent][-1])
    read_at, z_r = used_of[at], value[at]
    if len(np.unique(read_at)) < 2:
        raise InputError(
            "from_track: fewer than 2 places keep a consistent altitude "
            f"(|grade| <= {MAX_ABS_GRADE} within {ALTITUDE_TOLERANCE_M} m)"
        )
    h_p, z_p = _finite_profile(h[read_at], z_r, "from_track")
    grid, z_grid = _smooth_profile(h_p, z_p, spacing_m, smoothing_m)
    z_smooth = np.interp(h, grid, z_grid)
    s = np.concatenate(([0.0], np.cumsum(np.hypot(dh, np.diff(z_smooth)))))
    gm = map_from_altitude(s[read_at], z_r, spacing_m=spacing_m, smoothing_m=smoothing_m)
    # where each map sample is: the track's positions over its s, on the map's grid
    lat_m, lon_m = np.interp(gm.s_m, s, lat_u), np.interp(gm.s_m, s, lon_u)
    return GradeMap(gm.s_m, gm.altitude_m, gm.grade, lat_m, lon_m), report


def build_map(path: PathLike, *, spacing_m: float = 5.0, smoothing_m: float = 50.0) -> GradeMap:
    """Build a grade map from a file: :func:`build_map_report` without the report."""
    return build_map_report(path, spacing_m=spacing_m, smoothing_m=smoothing_m)[0]


def build_map_report(
    path: PathLike,
    *,
    spacing_m: float = 5.0,
    smoothing_m: float = 50.0,
    standstill_m: float = STANDSTILL_RADIUS_M,
    held_altitude: bool | None = None,
    distance: str = "wgs84",
) -> tuple[GradeMap, TrackReport]:
    """Build a grade map from a file, with what was dropped or rejected.

    - GPX, or CSV with latitude/longitude/altitude columns: :func:`load_track` then
      :func:`map_from_track`.
    - CSV with ``s_m`` and ``altitude_m`` (along-road profile): when it also has a ``grade``
      column it is a finished map and is loaded as is (:func:`load_grade_map`, no second
      smoothing); otherwise :func:`map_from_altitude` with ``spacing_m``/``smoothing_m``.
      A profile is taken as it is: its report counts its rows and nothing dropped.
    """
    p = Path(path)
    if not is_gpx(p):
        table = read_table(p, MAP_WORDING)
        if table.has("s_m") and table.has("altitude_m"):
            as_is = TrackReport(
                len(table.rows), 0, 0, len(table.rows), 0, False, len(table.rows), 0
            )
            if table.has("grade"):
                return load_grade_map(p), as_is
            s = table.column("s_m")
            z = table.column("altitude_m")
            try:
                gm = map_from_altitude(s, z, spacing_m=spacing_m, smoothing_m=smoothing_m)
            except InputError as exc:
                raise InputError(f"{path}: {exc}") from None
            return gm, as_is
    lat, lon, alt = load_track(p)
    try:
        return map_from_track(
            lat,
            lon,
            alt,
            spacing_m=spacing_m,
            smoothing_m=smoothing_m,
            standstill_m=standstill_m,
            held_altitude=held_altitude,
            distance=distance,
        )
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------- helpers


def _float_arrays(*named: tuple[str, npt.ArrayLike]) -> list[FloatArray]:
    out = []
    for name, value in named:
        try:
            arr = np.array(value, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{name} is not numeric ({exc})") from None
        out.append(arr)
    return out


def _finite_profile(
    s_m: npt.ArrayLike, altitude_m: npt.ArrayLike, where: str
) -> tuple[FloatArray, FloatArray]:
    """Sorted unique-s profile (duplicates averaged); non-finite input is an error."""
    s, z = _float_arrays(("s_m", s_m), ("altitude_m", altitude_m))
    if len(s) != len(z):
        raise InputError(f"{where}: s_m and altitude_m differ in length ({len(s)}, {len(z)})")
    for name, arr in (("s_m", s), ("altitude_m", z)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise InputError(
                f"{where}: {name} has {bad.size} non-finite value(s), first at index {bad[0]}"
            )
    s_u, inverse = np.unique(s, return_inverse=True)
    if len(s_u) < 2:
        raise InputError(f"{where}: needs at least 2 distinct s_m values, got {len(s_u)}")
    z_u = np.bincount(inverse, weights=z) / np.bincount(inverse)
    return s_u, z_u


def _smooth_profile(
    s: FloatArray, z: FloatArray, spacing_m: float, smoothing_m: float
) -> tuple[FloatArray, FloatArray]:
    """Resample ``z(s)`` (s sorted, unique) to a uniform grid and Savitzky-Golay smooth it."""
    if not (math.isfinite(spacing_m) and spacing_m > 0.0):
        raise InputError(f"spacing_m must be a positive number, got {spacing_m!r}")
    if not (math.isfinite(smoothing_m) and smoothing_m >= 0.0):
        raise InputError(f"smoothing_m must be a number >= 0, got {smoothing_m!r}")
    length = float(s[-1] - s[0])
    n_steps = math.floor(length / spacing_m + 1e-9)
    if n_steps >= 1:
        grid = s[0] + spacing_m * np.arange(n_steps + 1, dtype=np.float64)
    else:
        grid = np.array([s[0], s[-1]], dtype=np.float64)
    z_grid = np.interp(grid, s, z)
    window = round(smoothing_m / spacing_m)
    if window % 2 == 0:
        window += 1
    if window > len(grid):
        window = len(grid) if len(grid) % 2 == 1 else len(grid) - 1
    if window >= 3:
        z_grid = savgol_filter(z_grid, window, 2, mode="interp")
    return grid, np.asarray(z_grid, dtype=np.float64)
