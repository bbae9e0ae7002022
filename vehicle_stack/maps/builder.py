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
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.signal import savgol_filter

from vehicle_stack.errors import InputError
from vehicle_stack.io.csvio import MAP_WORDING, PathLike, read_table
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.maps.grade_map import FloatArray, GradeMap
from vehicle_stack.maps.tracks import is_gpx, load_track

#: WGS84 mean Earth radius (m), used by the haversine distance (the tolerances of the
#: track repairs; the along-track distance is on the ellipsoid, :func:`geodesic_m`).
EARTH_RADIUS_M = 6371008.8
#: The horizontal distance of a track: ``"wgs84"`` (the ellipsoid's geodesic, the default) or
#: ``"sphere"`` (the haversine on the mean sphere, how the bundled maps were built).
DISTANCES = ("wgs84", "sphere")
#: Grades are clipped to this magnitude by :func:`map_from_altitude` (30 % is steeper than
#: any public road a car is driven on; larger values are GPS altitude artefacts).
MAX_ABS_GRADE = 0.3
#: Track points closer than this to the last kept point are dropped (repeated fixes).
MIN_POINT_SPACING_M = 0.5
#: Altitude readings may disagree by this much beyond what the road's grade explains (GPS
#: altitude noise between nearby fixes); a larger disagreement is physically impossible.
ALTITUDE_TOLERANCE_M = 5.0
#: A standing car reports a cloud of positions this wide (GPS jitter), see :func:`map_from_track`.
STANDSTILL_RADIUS_M = 5.0
#: A held altitude is assumed when at least this share of the moving steps repeat the altitude.
HELD_REPEAT_SHARE = 0.5
#: A jump between fixes longer than this many times the distance a car covers meanwhile (the
#: typical step per fix) is not driven: corrupt coordinates, see :func:`map_from_track`.
POSITION_SPIKE_STEPS = 100.0
#: Following a break in the altitude as an offset (two recordings joined at different levels)
#: costs as much as rejecting this many readings, see :func:`map_from_track`.
_OFFSET_COST = 100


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
       :func:`_position_spikes`.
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
       cost more than ``_OFFSET_COST`` readings, but not when the readings after it return
       to the level before an earlier break: a "no fix" run of any length that comes back
       is rejected (see :func:`_consistent_readings`).  (A run whose readings vary is not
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
    spike = _position_spikes(lat, lon)
    lat, lon, alt = lat[~spike], lon[~spike], alt[~spike]
    keep = _keep_moving(np.radians(lat), np.radians(lon), MIN_POINT_SPACING_M)
    if np.count_nonzero(keep) < 2:
        raise InputError(
            f"from_track: all points lie within {MIN_POINT_SPACING_M} m of the first one"
        )
    point = np.cumsum(keep) - 1  # the kept point of each point
    held = _is_held(point, alt) if held_altitude is None else bool(held_altitude)
    lat_k, lon_k = lat[keep], lon[keep]
    place = _places(lat_k, lon_k, point, alt, standstill_m)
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
    consistent = _consistent_readings(h[used_of[first]], h[used_of[last]], value[first])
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
    return gm, report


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


def haversine_m(
    lat1_deg: npt.ArrayLike,
    lon1_deg: npt.ArrayLike,
    lat2_deg: npt.ArrayLike,
    lon2_deg: npt.ArrayLike,
) -> FloatArray:
    """Great-circle distance (m) on the WGS84 mean sphere, element-wise."""
    return _haversine_rad(
        np.radians(lat1_deg), np.radians(lon1_deg), np.radians(lat2_deg), np.radians(lon2_deg)
    )


def geodesic_m(
    lat1_deg: npt.ArrayLike,
    lon1_deg: npt.ArrayLike,
    lat2_deg: npt.ArrayLike,
    lon2_deg: npt.ArrayLike,
) -> FloatArray:
    """Geodesic distance (m) on the WGS84 ellipsoid, element-wise (geographiclib's
    ``Geodesic.WGS84.Inverse``, accurate to nanometres).

    A plain loop: about 50 us a pair (0.1 s for the 1818 points of the bundled Omaha drive),
    once per map build.  pyproj's vectorized ``Geod.inv`` is 100 times faster on the same
    algorithm, but brings PROJ, a compiled library with its data, for a step that is not the
    build's slowest.
    """
    from geographiclib.geodesic import Geodesic

    a1, o1, a2, o2 = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (lat1_deg, lon1_deg, lat2_deg, lon2_deg))
    )
    inverse = Geodesic.WGS84.Inverse
    mask = Geodesic.DISTANCE
    flat = [
        inverse(p, q, r, t, mask)["s12"]
        for p, q, r, t in zip(
            a1.ravel().tolist(),
            o1.ravel().tolist(),
            a2.ravel().tolist(),
            o2.ravel().tolist(),
            strict=True,
        )
    ]
    d: FloatArray = np.asarray(flat, dtype=float).reshape(a1.shape)
    return d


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


def _position_spikes(lat: FloatArray, lon: FloatArray) -> npt.NDArray[np.bool_]:
    """Mask of the points of corrupt fixes (a fix: a run of points at one position).

    The typical step ``d`` is the median distance between consecutive fixes and ``K`` is
    :data:`POSITION_SPIKE_STEPS`.  While ``m`` fixes go by a car covers about ``m * d``, so
    a step longer than ``K`` times that is a jump no car makes; the fixes it isolates are
    corrupt:

    - a run out and back: the ``m`` fixes from a jump to the first later jump that lands
      close to the fix before the first one, when both jumps are longer than
      ``K * max(across, m * d)``, ``across`` the distance between the fix before the run
      and the fix after it (a receiver's latitude at 0 for one or more fixes while its
      longitude keeps moving);
    - a prefix (suffix): the ``m`` fixes before (after) a jump longer than ``K * m * d``,
      when they are fewer than the rest of the track (a receiver's first fix at 0,0).

    The candidates are taken clearest first (the largest ratio of the shorter jump to its
    bound), each only when no fix on either side of its jumps is corrupt yet: a jump
    explained by a corrupt fix does not make the track beside it a run.  A GPS dropout in
    the middle (a jump that does not come back, the track continuing from the far side) and
    a U-turn (a jump back of an ordinary step) are kept.  (A dropout right after the first
    or before the last ``m`` fixes, longer than ``K * m * d``, or a dead end driven into and
    out of without a fix on either way, cannot be told from corrupt fixes: those fixes are
    dropped.)"""
    new_fix = np.concatenate(([True], (np.diff(lat) != 0.0) | (np.diff(lon) != 0.0)))
    la, lo = lat[new_fix], lon[new_fix]
    n = len(la)
    if n < 3:
        return np.zeros(len(lat), dtype=bool)
    step = haversine_m(la[:-1], lo[:-1], la[1:], lo[1:])
    d = float(np.median(step))
    limit = POSITION_SPIKE_STEPS * d
    jump = np.flatnonzero(step > limit)  # step i: from fix i to fix i + 1
    runs: list[tuple[float, int, int]] = []  # (-clearness, first fix, last fix)
    for k, i in enumerate(jump.tolist()):
        if step[i] > limit * (i + 1) and 2 * (i + 1) < n:
            runs.append((-step[i] / (limit * (i + 1)), 0, i))  # a prefix
        if step[i] > limit * (n - 1 - i) and 2 * (n - 1 - i) < n:
            runs.append((-step[i] / (limit * (n - 1 - i)), i + 1, n - 1))  # a suffix
        stop = int(np.searchsorted(jump, i + step[i] / limit))  # (j - i) * K * d < the jump
        for lo_k, hi_k in ((k + 1, min(k + 9, stop)), (k + 9, stop)):  # the near ones first
            later = jump[lo_k:hi_k]
            if later.size == 0:
                continue
            across = haversine_m(la[i], lo[i], la[later + 1], lo[later + 1])
            clear = np.minimum(step[i], step[later]) / (
                POSITION_SPIKE_STEPS * np.maximum(across, (later - i) * d)
            )
            if np.any(clear > 1.0):
                c = int(np.argmax(clear > 1.0))
                runs.append((-float(clear[c]), i + 1, int(later[c])))
                break
    corrupt = np.zeros(n, dtype=bool)
    for _, a, b in sorted(runs):  # a jump already explained by a corrupt fix explains no more
        if (a > 0 and np.any(corrupt[a - 1 : a + 1])) or (b < n - 1 and np.any(corrupt[b : b + 2])):
            continue
        corrupt[a : b + 1] = True
    return corrupt[np.cumsum(new_fix) - 1]


def _is_held(point: npt.NDArray[np.intp], alt: FloatArray) -> bool:
    """True when at least ``HELD_REPEAT_SHARE`` of the steps from one kept point to the next
    repeat the altitude (``point``: the kept point of each point)."""
    moving = np.diff(point) > 0
    if not np.any(moving):
        return False
    return bool(np.mean(alt[1:][moving] == alt[:-1][moving]) >= HELD_REPEAT_SHARE)


class _Places(NamedTuple):
    """Runs of kept points taken as one place (``of_point``: the place of each kept point),
    which of them merge their altitude readings, and the median altitude of each."""

    of_point: npt.NDArray[np.intp]
    merged: npt.NDArray[np.bool_]
    median: FloatArray


def _places(
    lat_k: FloatArray,
    lon_k: FloatArray,
    point: npt.NDArray[np.intp],
    alt: FloatArray,
    radius_m: float,
) -> _Places:
    """Places: runs of kept points within ``radius_m`` of the run's first one (a standing
    car's cloud of positions; ``lat_k``/``lon_k``: the kept points).  A place merges when the
    altitudes of its points (``point``: the kept point of each point) spread more than a road
    could rise across it, ``MAX_ABS_GRADE * 2 * reach + ALTITUDE_TOLERANCE_M`` with ``reach``
    the farthest point from the first (the distance summed over the jitter would count the
    cloud as road).  The median is over all its points, so the time spent standing does not
    matter."""
    of_point = np.cumsum(_keep_moving(np.radians(lat_k), np.radians(lon_k), radius_m)) - 1
    first_k = np.flatnonzero(np.diff(of_point, prepend=-1))
    anchor = first_k[of_point]
    reach = np.maximum.reduceat(haversine_m(lat_k[anchor], lon_k[anchor], lat_k, lon_k), first_k)
    of_row = of_point[point]
    starts = np.flatnonzero(np.diff(of_row, prepend=-1))
    spread = np.maximum.reduceat(alt, starts) - np.minimum.reduceat(alt, starts)
    merged = spread > MAX_ABS_GRADE * 2.0 * reach + ALTITUDE_TOLERANCE_M
    ends = np.append(starts[1:], len(alt))
    median = np.full(len(starts), np.nan)
    for i in np.flatnonzero(merged):
        median[i] = np.median(alt[starts[i] : ends[i]])
    return _Places(of_point, merged, median)


def _consistent_readings(
    h_first: FloatArray, h_last: FloatArray, z: FloatArray
) -> npt.NDArray[np.bool_]:
    """Mask of the largest set of altitude readings that a road can join.

    Reading ``k`` is the altitude ``z[k]`` over the distances ``h_first[k]..h_last[k]`` (one
    point, or a run of points repeating a held value), in track order.  Consecutive readings
    repeating one value are one *unit*, kept or rejected whole (a receiver repeating a value,
    as the -111 m of a long "no fix", says one thing however often).  Two consecutive kept
    units must be *consistent*, ``|dz| <= MAX_ABS_GRADE * dh + ALTITUDE_TOLERANCE_M`` with
    ``dh`` from the end of the first to the start of the second; consecutive units that are
    not are a *break*.  Across a break a unit may instead follow its predecessor as an
    *offset* (two recordings joined at different levels), which costs as much as rejecting
    ``_OFFSET_COST`` readings: an offset is kept rather than losing a side of it that has
    more readings (the shorter side is rejected).  Among the sets rejecting the fewest
    readings, the one with the least total climb and descent ``sum |dz|`` (the flattest road
    the readings allow: a -111 m reading between readings of 70 and 134 m loses to either).

    A level that comes back is not an offset.  After a break, a unit may also follow the
    unit before the latest earlier break that it is consistent with, rejecting the run
    between whatever its length (the last good reading before a dropout); when it
    *returns* to that unit (nearer to its altitude than to its own predecessor's, and than
    the far side of that earlier break is), it cannot follow its predecessor as an offset:
    a dropout out and back is rejected, not kept between two offsets.

    Dynamic programming over the units (the best set up to each unit, that unit kept),
    sequential by nature.  Besides the unit before an earlier break, a unit may follow the
    units ending up to ``_OFFSET_COST`` readings before it (rejecting more costs more than an
    offset).  The walk back over the earlier breaks stops at the first consistent unit, or
    when no unit that far back can reject as few readings as the best link found.  A track
    whose consecutive readings are all consistent is kept whole without the search.
    """
    n = len(z)
    gap = h_first[1:] - h_last[:-1]
    if bool(np.all(np.abs(np.diff(z)) <= MAX_ABS_GRADE * gap + ALTITUDE_TOLERANCE_M)):
        return np.ones(n, dtype=bool)
    first = np.flatnonzero(np.diff(z, prepend=np.nan) != 0.0)  # the first reading of a unit
    last = np.append(first[1:], n) - 1
    m = len(first)
    zu, h_in, h_out = z[first], h_first[first], h_last[last]
    brk = np.abs(np.diff(zu)) > MAX_ABS_GRADE * (h_in[1:] - h_out[:-1]) + ALTITUDE_TOLERANCE_M
    brk_l = [False, *brk.tolist()]  # a break before unit s
    first_l, last_l = first.tolist(), last.tolist()
    z_l, h_in_l, h_out_l = zu.tolist(), h_in.tolist(), h_out.tolist()
    before_brk: list[int] = []  # the units followed by a break, up to s - 2
    rejected = np.empty(m)  # fewest rejections among readings 0..last[s], unit s kept
    climb = np.empty(m)  # and the least sum |dz| of such a set
    prev = np.full(m, -1)
    floor = [0.0] * m  # min of rejected[u] - last[u] over the units u <= s
    lo = 0
    for s in range(m):
        fs = first_l[s]
        best = (float(fs), 0.0, -1)  # all readings before s rejected
        while last_l[lo] < fs - 1 - _OFFSET_COST:
            lo += 1
        if lo < s:
            dz = np.abs(z_l[s] - zu[lo:s])
            ok = dz <= MAX_ABS_GRADE * (h_in_l[s] - h_out[lo:s]) + ALTITUDE_TOLERANCE_M
            rej = np.where(ok, rejected[lo:s] + (fs - 1 - last[lo:s]), np.inf)
            r_min = float(rej.min())
            if r_min <= best[0]:
                cl = np.where(rej == r_min, climb[lo:s] + dz, np.inf)
                i = int(np.argmin(cl))
                best = min(best, (r_min, float(cl[i]), lo + i))
        if brk_l[s]:
            returns = False
            for a in reversed(before_brk):  # the breaks before s - 1, latest first
                if floor[a] + fs - 1 > best[0]:
                    break  # no unit up to a can be followed rejecting as few readings
                dz_a = abs(z_l[s] - z_l[a])
                if dz_a <= MAX_ABS_GRADE * (h_in_l[s] - h_out_l[a]) + ALTITUDE_TOLERANCE_M:
                    link = (float(rejected[a]) + fs - 1 - last_l[a], float(climb[a]) + dz_a, a)
                    best = min(best, link)
                    near = min(abs(z_l[s] - z_l[s - 1]), abs(z_l[a + 1] - z_l[a]))
                    returns = dz_a < near
                    break
            if not returns:
                dz_p = abs(z_l[s] - z_l[s - 1])
                offset = (float(rejected[s - 1]) + _OFFSET_COST, float(climb[s - 1]) + dz_p, s - 1)
                best = min(best, offset)
            before_brk.append(s - 1)
        rejected[s], climb[s], prev[s] = best
        floor[s] = min(floor[s - 1], best[0] - last_l[s]) if s else best[0] - last_l[s]
    total = rejected + (n - 1 - last)  # the readings after s rejected
    ends = np.flatnonzero(total == total.min())
    s = int(ends[np.argmin(climb[ends])])
    keep = np.zeros(n, dtype=bool)
    while s >= 0:
        keep[first[s] : last[s] + 1] = True
        s = int(prev[s])
    return keep


def _keep_moving(lat_rad: FloatArray, lon_rad: FloatArray, min_m: float) -> npt.NDArray[np.bool_]:
    """Mask of the points at least ``min_m`` from the previously kept point (first kept).

    Sequential by nature (which point is "last kept" depends on the earlier decisions), so a
    plain loop; consecutive points already farther apart than ``min_m`` from their predecessor
    *and* whose predecessor was kept need no distance computation, which is the common case.
    """
    n = len(lat_rad)
    step = _haversine_rad(lat_rad[:-1], lon_rad[:-1], lat_rad[1:], lon_rad[1:])
    keep = np.ones(n, dtype=bool)
    if n < 2 or bool(np.all(step >= min_m)):
        return keep
    lat_l, lon_l = lat_rad.tolist(), lon_rad.tolist()
    cos_l = np.cos(lat_rad).tolist()
    step_l = step.tolist()
    last = 0
    prev_kept = True
    for i in range(1, n):
        if prev_kept and step_l[i - 1] >= min_m:
            last, prev_kept = i, True
            continue
        a = (
            math.sin((lat_l[i] - lat_l[last]) / 2.0) ** 2
            + cos_l[i] * cos_l[last] * math.sin((lon_l[i] - lon_l[last]) / 2.0) ** 2
        )
        d = 2.0 * EARTH_RADIUS_M * math.asin(math.sqrt(min(max(a, 0.0), 1.0)))
        if d >= min_m:
            last, prev_kept = i, True
        else:
            keep[i] = False
            prev_kept = False
    return keep


def _haversine_rad(
    lat1: FloatArray, lon1: FloatArray, lat2: FloatArray, lon2: FloatArray
) -> FloatArray:
    """:func:`haversine_m` of angles in radians."""
    a = (
        np.sin((lat2 - lat1) / 2.0) ** 2
        + np.cos(lat1) * np.cos(lat2) * np.sin((lon2 - lon1) / 2.0) ** 2
    )
    d: FloatArray = 2.0 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))
    return d
