"""Tests of the prior road-grade map p(s): lookup, builder, tracks, files (vehicle_stack.maps)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic

import vehicle_stack
from vehicle_stack.cli import main
from vehicle_stack.errors import InputError
from vehicle_stack.io.map_files import load_grade_map, save_grade_map
from vehicle_stack.maps.builder import (
    build_map,
    build_map_report,
    map_from_altitude,
    map_from_track,
)
from vehicle_stack.maps.geodesy import EARTH_RADIUS_M, geodesic_m, haversine_m
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.maps.repairs import MAX_ABS_GRADE
from vehicle_stack.maps.tracks import load_track

SHARED_DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
ROADS = Path(vehicle_stack.__file__).resolve().parent / "data" / "roads"
M_PER_DEG = EARTH_RADIUS_M * math.pi / 180.0


def needs_shared(*parts: str) -> Path:
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared real data not available ({path} does not exist)")
    return path


# ---------------------------------------------------------------------- analytic profiles
def cubic(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    z = 100.0 + 0.02 * s + 2e-5 * s**2 - 1e-8 * s**3
    dz = 0.02 + 4e-5 * s - 3e-8 * s**2
    d2z = 4e-5 - 6e-8 * s
    return z, dz, d2z


def test_from_altitude_polynomial_matches_analytic_derivative() -> None:
    rng = np.random.default_rng(1)
    s = np.sort(np.concatenate(([0.0, 2000.0], rng.uniform(0.0, 2000.0, 300))))
    z, _, _ = cubic(s)
    m = map_from_altitude(s, z, spacing_m=5.0, smoothing_m=50.0)
    assert m.s_min == 0.0
    assert m.s_max == 2000.0
    assert m.length_m == 2000.0
    np.testing.assert_allclose(np.diff(m.s_m), 5.0)
    z_true, dz_true, _ = cubic(m.s_m)
    np.testing.assert_allclose(m.altitude_m, z_true, atol=0.01)
    np.testing.assert_allclose(m.grade, dz_true, atol=1e-3)
    # dp/ds: on samples already on the grid (no interpolation kinks) it is the analytic z''.
    s_grid = np.arange(0.0, 2000.1, 5.0)
    m = map_from_altitude(s_grid, cubic(s_grid)[0], spacing_m=5.0, smoothing_m=50.0)
    mid = 0.5 * (m.s_m[1:] + m.s_m[:-1])
    inner = (mid > 50.0) & (mid < 1950.0)
    d2z_mid = cubic(mid)[2]
    np.testing.assert_allclose(m.dgrade_ds_at(mid)[inner], d2z_mid[inner], atol=1e-7)
    assert np.max(np.abs(d2z_mid[inner])) > 5e-5  # 100 times the tolerance


def test_from_altitude_sorts_averages_duplicates_and_keeps_uniform_grid() -> None:
    s = np.array([30.0, 0.0, 10.0, 10.0, 20.0, 33.0])
    z = np.array([3.0, 0.0, 0.5, 1.5, 2.0, 3.3])
    m = map_from_altitude(s, z, spacing_m=10.0, smoothing_m=0.0)
    np.testing.assert_array_equal(m.s_m, [0.0, 10.0, 20.0, 30.0])  # 3 m remainder dropped
    np.testing.assert_allclose(m.altitude_m, [0.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(m.grade, 0.1)
    short = map_from_altitude([0.0, 2.0], [0.0, 0.1], spacing_m=5.0)
    np.testing.assert_array_equal(short.s_m, [0.0, 2.0])
    np.testing.assert_allclose(short.grade, 0.05)


def test_from_altitude_smoothing_reduces_grade_noise_and_clips() -> None:
    rng = np.random.default_rng(2)
    s = np.arange(0.0, 5000.0, 10.0)
    z_true = 20.0 * np.sin(2 * np.pi * s / 2000.0)
    z = z_true + rng.normal(0.0, 0.5, s.size)
    true_grade = 20.0 * 2 * np.pi / 2000.0 * np.cos(2 * np.pi * s / 2000.0)
    raw = map_from_altitude(s, z, spacing_m=5.0, smoothing_m=0.0)
    smooth = map_from_altitude(s, z, spacing_m=5.0, smoothing_m=200.0)
    err_raw = np.std(raw.grade_at(s) - true_grade)
    err_smooth = np.std(smooth.grade_at(s) - true_grade)
    assert err_smooth < 0.25 * err_raw
    assert err_smooth < 0.01
    cliff = map_from_altitude([0.0, 10.0, 20.0], [0.0, 0.0, 9.0], smoothing_m=0.0)
    assert np.max(np.abs(cliff.grade)) == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("spacing", "smoothing"), [(0.0, 50.0), (-1.0, 50.0), (math.nan, 50.0), (5.0, -1.0)]
)
def test_from_altitude_rejects_bad_parameters(spacing: float, smoothing: float) -> None:
    with pytest.raises(InputError):
        map_from_altitude([0.0, 100.0], [0.0, 1.0], spacing_m=spacing, smoothing_m=smoothing)


def test_from_altitude_rejects_bad_profiles() -> None:
    with pytest.raises(InputError, match="non-finite"):
        map_from_altitude([0.0, 1.0, 2.0], [0.0, math.nan, 1.0])
    with pytest.raises(InputError, match="distinct"):
        map_from_altitude([1.0, 1.0], [0.0, 1.0])
    with pytest.raises(InputError, match="length"):
        map_from_altitude([0.0, 1.0, 2.0], [0.0, 1.0])


# ---------------------------------------------------------------------- the map itself
def test_evaluation_interpolates_and_clamps() -> None:
    m = GradeMap(
        np.array([0.0, 10.0, 30.0]), np.array([0.0, 0.5, 1.0]), np.array([0.05, 0.05, 0.01])
    )
    assert isinstance(m.grade_at(5.0), float)
    assert m.grade_at(20.0) == pytest.approx(0.03)
    assert m.grade_at(-5.0) == pytest.approx(0.05)
    assert m.grade_at(100.0) == pytest.approx(0.01)
    out = m.grade_at(np.array([0.0, 20.0]))
    assert isinstance(out, np.ndarray)
    np.testing.assert_allclose(out, [0.05, 0.03])
    assert isinstance(m.grade_at(np.float64(5.0)), float)
    assert isinstance(m.grade_at(np.array(5.0)), np.ndarray)
    np.testing.assert_allclose(m.altitude_at([10.0, 30.0]), [0.5, 1.0])
    assert m.altitude_at(20.0) == pytest.approx(0.75)
    assert m.altitude_at(50.0) == pytest.approx(1.0)
    d = m.dgrade_ds_at(np.array([-1.0, 0.0, 5.0, 10.0, 20.0, 30.0, 31.0, math.nan]))
    np.testing.assert_allclose(d[:7], [0.0, 0.0, 0.0, -0.002, -0.002, -0.002, 0.0])
    assert math.isnan(d[7])
    assert isinstance(m.dgrade_ds_at(20.0), float)
    assert m.contains(0.0)
    assert m.contains(30.0)
    assert not m.contains(30.1)
    assert not m.contains(math.nan)


def test_map_arrays_are_read_only_copies() -> None:
    s = np.array([0.0, 1.0])
    m = GradeMap(s, np.zeros(2), np.zeros(2))
    s[1] = 5.0
    assert m.s_max == 1.0
    with pytest.raises(ValueError):
        m.grade[0] = 0.5


@pytest.mark.parametrize(
    ("s", "z", "p", "message"),
    [
        ([0.0, 1.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], "strictly increasing"),
        ([0.0, 2.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], "strictly increasing"),
        ([0.0, 1.0], [0.0, 0.0], [0.0, 1.0], "grade"),
        ([0.0, 1.0], [0.0, math.nan], [0.0, 0.0], "non-finite"),
        ([0.0, 1.0], [0.0, 0.0], [0.0], "length"),
        ([0.0], [0.0], [0.0], "at least 2"),
        ([[0.0, 1.0]], [[0.0, 0.0]], [[0.0, 0.0]], "1-D"),
        (["a", "b"], [0.0, 0.0], [0.0, 0.0], "numeric"),
    ],
)
def test_map_validation(s: object, z: object, p: object, message: str) -> None:
    with pytest.raises(InputError, match=message):
        GradeMap(s, z, p)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- tracks
def north_line(
    n: int = 201, step_m: float = 10.0, slope: float = 0.05
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Straight track due north from 45 N 7 E, climbing ``slope`` m per horizontal m (the
    points ``step_m`` apart on the WGS84 meridian)."""
    h = step_m * np.arange(n)
    lat = np.array([Geodesic.WGS84.Direct(45.0, 7.0, 0.0, x)["lat2"] for x in h])
    return lat, np.full(n, 7.0), 200.0 + slope * h


def east_line(
    length_m: float = 10_000.0, step_m: float = 10.0, lat_deg: float = 37.7
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A flat track due east along the parallel ``lat_deg`` (not a geodesic: a GPS track of
    a road that keeps its latitude), ``step_m`` apart on the parallel, 100 m high."""
    a, f = Geodesic.WGS84.a, Geodesic.WGS84.f
    e2 = f * (2.0 - f)
    phi = math.radians(lat_deg)
    parallel_radius = a * math.cos(phi) / math.sqrt(1.0 - e2 * math.sin(phi) ** 2)
    h = np.arange(0.0, length_m + step_m / 2, step_m)
    lon = -122.0 + np.degrees(h / parallel_radius)
    return np.full(h.size, lat_deg), lon, np.full(h.size, 100.0)


def test_haversine_meridian_and_equator() -> None:
    assert haversine_m(45.0, 7.0, 46.0, 7.0) == pytest.approx(M_PER_DEG, rel=1e-12)
    assert haversine_m(0.0, 10.0, 0.0, 11.0) == pytest.approx(M_PER_DEG, rel=1e-12)
    np.testing.assert_allclose(haversine_m([0.0, 10.0], [0.0, 0.0], [0.0, 10.0], [0.0, 0.0]), 0.0)


def test_from_track_straight_climb_known_geometry() -> None:
    lat, lon, alt = north_line()
    m = map_from_track(lat, lon, alt, spacing_m=5.0, smoothing_m=50.0)[0]
    along = 2000.0 * math.hypot(1.0, 0.05)
    assert m.s_min == 0.0
    assert m.s_max == pytest.approx(5.0 * math.floor(along / 5.0))
    np.testing.assert_allclose(m.grade, math.sin(math.atan(0.05)), atol=1e-6)
    np.testing.assert_allclose(m.altitude_at(m.s_m), 200.0 + m.s_m * math.sin(math.atan(0.05)))


def test_from_track_drops_invalid_and_standstill_points() -> None:
    lat, lon, alt = north_line()
    ref = map_from_track(lat, lon, alt)[0]
    jitter = 0.2 / M_PER_DEG  # 0.2 m
    idx = 100
    stop_lat = lat[idx] + jitter * np.array([1.0, -1.0, 0.5, 0.0, 1.0])
    lat2 = np.concatenate((lat[:idx], stop_lat, [math.nan, lat[idx]], lat[idx:]))
    lon2 = np.concatenate((lon[:idx], np.full(5, 7.0), [7.0, 7.0], lon[idx:]))
    alt2 = np.concatenate((alt[:idx], np.full(5, alt[idx] + 3.0), [alt[idx], math.nan], alt[idx:]))
    with_junk = map_from_track(
        np.concatenate(([91.0], lat2)), np.concatenate(([7.0], lon2)), np.concatenate(([0.0], alt2))
    )[0]
    assert with_junk.length_m == pytest.approx(ref.length_m, abs=0.5)


def test_from_track_altitude_noise_does_not_inflate_distance() -> None:
    rng = np.random.default_rng(3)
    lat, lon, _ = north_line(n=501, slope=0.0)
    alt = 300.0 + rng.normal(0.0, 1.0, lat.size)
    naive = np.sum(np.hypot(10.0, np.diff(alt)))
    assert naive > 5000.0 * 1.005  # the naive length is visibly inflated
    m = map_from_track(lat, lon, alt, smoothing_m=200.0)[0]
    assert 4995.0 <= m.s_max <= 5000.0 * 1.0005


def test_from_track_errors() -> None:
    with pytest.raises(InputError, match="at least 2"):
        map_from_track([45.0, math.nan], [7.0, 7.0], [1.0, 1.0])[0]
    with pytest.raises(InputError, match=r"0\.5 m"):
        map_from_track([45.0, 45.0, 45.0], [7.0, 7.0, 7.0], [1.0, 2.0, 3.0])[0]
    with pytest.raises(InputError, match="length"):
        map_from_track([45.0, 45.1], [7.0, 7.0], [1.0])[0]


# ---------------------------------------------------------------------- real-track artefacts
def test_altitude_outliers_are_rejected_and_counted() -> None:
    """A run of three -111 m "no fix" readings and one reading 40 m off on a 5 % climb: no
    road joins them to their neighbours 10 m away, so they are rejected (and counted) and
    the map is the climb itself (the builder as shipped put the grade at the 0.3 clip)."""
    lat, lon, alt = north_line(slope=0.05)
    alt[[60, 61, 62]] = -111.0
    alt[140] += 40.0
    m, report = map_from_track(lat, lon, alt)
    assert report.altitude_outliers == 4
    assert report.altitude_readings == lat.size
    assert not report.held_altitude
    np.testing.assert_allclose(m.grade, math.sin(math.atan(0.05)), atol=1e-6)
    assert m.altitude_m.min() > 199.0


@pytest.mark.parametrize("run", [99, 101, 150, 300])
def test_long_no_fix_run_that_comes_back_is_rejected(run: int) -> None:
    """100 s and more of "no fix" -111 m at 1 Hz (10 m steps, not held) on a 2 % climb: the
    readings after the run return to the level before it, so the run is rejected whatever
    its length.  The builder as shipped looked back 100 readings only: from 101 on it kept
    the run (as two jumps: 0 outliers, min altitude -112.7 m, grade at the 0.3 clip)."""
    lat, lon, alt = north_line(n=1001, slope=0.02)
    alt[200 : 200 + run] = -111.0
    m, report = map_from_track(lat, lon, alt)
    assert not report.held_altitude
    assert report.altitude_outliers == run
    assert m.altitude_m.min() > 199.0
    np.testing.assert_allclose(m.grade, math.sin(math.atan(0.02)), atol=1e-6)


@pytest.mark.parametrize(("first_level", "outliers"), [(500, 0), (950, 50)])
def test_an_offset_keeps_both_sides_unless_one_is_short(first_level: int, outliers: int) -> None:
    """Two recordings joined 400 m apart in level (too far for a 0.3 ramp over the 100
    readings an offset costs): the offset is kept with both sides; a side of 50 readings is
    rejected instead."""
    lat, lon, alt = north_line(n=1000, slope=0.02)
    alt[first_level:] += 400.0
    m, report = map_from_track(lat, lon, alt)
    assert report.altitude_outliers == outliers
    assert m.altitude_m.min() < 201.0
    assert (m.altitude_m.max() > 500.0) == (outliers == 0)


def test_outliers_at_the_start_and_a_track_with_no_consistent_altitude() -> None:
    lat, lon, alt = north_line(slope=0.02)
    alt[:2] = 90.0  # the receiver's first altitudes, before it converged
    m, report = map_from_track(lat, lon, alt)
    assert report.altitude_outliers == 2
    assert m.s_min == pytest.approx(2 * 10.0 * math.hypot(1.0, 0.02), abs=0.1)
    np.testing.assert_allclose(m.grade, math.sin(math.atan(0.02)), atol=1e-6)
    with pytest.raises(InputError, match="consistent altitude"):
        map_from_track([45.0, 45.0001], [7.0, 7.0], [100.0, 200.0])[0]


def held_descent(
    fix_every: int = 10, refresh: int = 6
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A 3 km descent at -3 % in 1 Hz rows 10 m apart, recorded like the Twizy drives: a GPS
    fix every ``fix_every`` rows (repeated in between), the altitude rounded to whole metres
    and refreshed only every ``refresh`` fixes (held in between, then a jump); the grade."""
    lat, lon, true_alt = north_line(n=301, slope=-0.03)
    row = np.arange(lat.size)
    fix = row - row % fix_every
    refreshed = row - row % (fix_every * refresh)
    return lat[fix], lon[fix], np.round(true_alt[refreshed]), math.sin(math.atan(-0.03))


def test_held_altitude_staircase_is_detected_and_joined_where_it_changes() -> None:
    """One value held over 600 m (6 fixes), then an 18 m jump: following the staircase (as
    the builder as shipped did) leaves spikes below -10 % that a 200 m smoothing does not
    remove; the readings where the value changes, joined linearly, give the descent."""
    lat, lon, alt, grade = held_descent()
    m, report = map_from_track(lat, lon, alt, smoothing_m=200.0)
    assert report.held_altitude
    assert report.altitude_readings == 6  # one per held value
    assert report.altitude_outliers == 0
    np.testing.assert_allclose(m.grade, grade, atol=1e-4)
    staircase = map_from_track(lat, lon, alt, smoothing_m=200.0, held_altitude=False)[0]
    assert staircase.grade.min() < -0.1


def test_quantized_altitude_refreshed_at_every_fix_is_read_where_it_changes() -> None:
    """Whole metres at every 10 m fix of a 3 % descent (0.3 m per fix) repeat on most
    steps: detected as held, and the 1 m staircase read where it changes is 3 times closer
    to the grade than the staircase itself (the 1 m steps, 30 or 40 m apart, remain)."""
    lat, lon, alt, grade = held_descent(fix_every=1, refresh=1)
    m, report = map_from_track(lat, lon, alt)
    assert report.held_altitude
    staircase = map_from_track(lat, lon, alt, held_altitude=False)[0]
    inner = (m.s_m > 100.0) & (m.s_m < 2900.0)
    error = np.max(np.abs(m.grade[inner] - grade))
    assert error < np.max(np.abs(staircase.grade[inner] - grade)) / 3.0
    assert error < 0.01


def standstill_track() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A 2 % climb at 10 m steps with a 60 s stop halfway: the positions jitter by up to
    1.5 m around the stop (beating the 0.5 m repeat filter) while the altitude drifts
    125 -> 133 -> 137 m above the road's (10, 20, then 30 s); the road length."""
    lat, lon, alt = north_line(slope=0.02)
    rng = np.random.default_rng(7)
    jitter = rng.uniform(-1.5, 1.5, (2, 60)) / M_PER_DEG
    stop_lat = lat[100] + jitter[0]
    stop_lon = lon[100] + jitter[1] / math.cos(math.radians(45.0))
    drift = np.repeat([0.0, 8.0, 12.0], [10, 20, 30])
    lat = np.concatenate((lat[:100], stop_lat, lat[100:]))
    lon = np.concatenate((lon[:100], stop_lon, lon[100:]))
    alt = np.concatenate((alt[:100], alt[100] + drift, alt[100:]))
    return lat, lon, alt, 2000.0 * math.hypot(1.0, 0.02)


def test_standstill_jitter_and_altitude_drift_do_not_become_grade() -> None:
    """The stop's cloud of positions becomes one point with the median altitude, which no
    road joins to the readings 10 m before and after: rejected.  The builder as shipped put
    the 12 m drift on the jitter's few metres (grade at the 0.3 clip) and counted the
    jitter as distance."""
    lat, lon, alt, length = standstill_track()
    m, report = map_from_track(lat, lon, alt)
    assert report.standstills == 1
    assert report.altitude_outliers == 1
    assert m.length_m == pytest.approx(5.0 * math.floor(length / 5.0))
    np.testing.assert_allclose(m.grade, math.sin(math.atan(0.02)), atol=1e-4)
    # standstill_m=0: the jitter is kept as distance and the drift climbs on it
    jittery = map_from_track(lat, lon, alt, standstill_m=0.0)[0]
    assert jittery.length_m > length + 10.0
    assert np.max(jittery.grade) > 0.1


def test_corrupt_coordinate_is_dropped_and_counted() -> None:
    """A fix at latitude 0 in the middle of a track (as in the Twizy drive
    T1_06_30_2021_2): a jump of 5000 km out and back, dropped; a GPS dropout (a jump that
    does not come back) is kept."""
    lat, lon, alt = north_line()
    lat[100:103] = 0.0  # one corrupt fix, repeated on three points
    m, report = map_from_track(lat, lon, alt)
    assert report.position_outliers == 3
    assert m.length_m == pytest.approx(map_from_track(*north_line())[0].length_m)
    gap = np.ones(lat.size, dtype=bool)
    gap[50:150] = False  # 1 km without a fix
    lat, lon, alt = north_line()
    m, report = map_from_track(lat[gap], lon[gap], alt[gap])
    assert report.position_outliers == 0
    assert m.length_m == pytest.approx(map_from_track(lat, lon, alt)[0].length_m)


@pytest.mark.parametrize(
    ("where", "outliers"),
    [
        ("first", 1),  # a receiver's first fix at 0,0
        ("first two", 2),  # at 0,0 then at 7 N 0 E
        ("last", 1),
        ("middle run", 6),  # latitude 0 on two fixes, three points each, longitude moving
    ],
)
def test_corrupt_fixes_at_the_ends_and_in_runs_are_dropped(where: str, outliers: int) -> None:
    """The builder as shipped only caught one corrupt fix in the middle: it built maps of
    5,054 km (first fix), 5,061 km (first two), 5,057 km (last) and 10,013 km (a run of
    two) of this 3 km line.  Each jump is thousands of km where a car covers 10 m a fix."""
    lat, lon, alt = north_line(n=301)
    keep = np.ones(lat.size, dtype=bool)
    if where == "first":
        lat[0] = lon[0] = 0.0
        keep[0] = False
    elif where == "first two":
        lat[:2], lon[:2] = [0.0, 7.0], [0.0, 0.0]
        keep[:2] = False
    elif where == "last":
        lat[-1] = lon[-1] = 0.0
        keep[-1] = False
    else:
        lat[100:106] = 0.0
        lon[100:106] = 7.0 + np.repeat([0.0, 1e-3], 3)
        keep[100:106] = False
    m, report = map_from_track(lat, lon, alt)
    assert report.position_outliers == outliers
    ref = map_from_track(*north_line(n=301))[0]
    clean = map_from_track(*(a[keep] for a in north_line(n=301)))[0]
    assert m.length_m == pytest.approx(clean.length_m)
    assert m.length_m == pytest.approx(ref.length_m, abs=25.0)


def test_real_twizy_corrupt_runs_and_first_fixes_are_dropped() -> None:
    """T1_06_30_2021_2 with its latitude 0 held over 19 rows (two fixes, the longitude
    moving), or its first 3 rows at 0,0: the builder as shipped built maps of 7,605,605 m
    and 3,890,155 m; now the drive's own 46.5 km, every corrupt row counted."""
    path = needs_shared("roads", "rsk-twizy", "T1_06_30_2021_2.csv")
    lat, lon, alt = load_track(path)
    ref, ref_report = map_from_track(lat, lon, alt)
    assert ref_report.position_outliers == 4  # rows 3206..3209 at latitude 0
    run = lat.copy()
    run[3204:3223] = 0.0
    assert np.unique(lon[3204:3223]).size == 2
    m, report = map_from_track(run, lon, alt)
    assert report.position_outliers == 19
    assert m.length_m == pytest.approx(ref.length_m, abs=50.0)
    start_lat, start_lon = lat.copy(), lon.copy()
    start_lat[:3] = start_lon[:3] = 0.0
    m, report = map_from_track(start_lat, start_lon, alt)
    assert report.position_outliers == 3 + 4
    assert m.length_m == pytest.approx(ref.length_m, abs=50.0)


def test_map_build_json_reports_what_was_dropped(tmp_path: Path, capsys) -> None:
    lat, lon, alt = north_line(n=101, slope=0.03)
    alt[40] = -111.0
    lat[70] = 0.0
    rows = [f"{a:.9f},{b:.9f},{c:.2f}" for a, b, c in zip(lat, lon, alt, strict=True)]
    rows[10] = f"{lat[10]:.9f},{lon[10]:.9f},"
    track = tmp_path / "track.csv"
    track.write_text("lat,lon,alt\n" + "\n".join(rows) + "\n")
    out = tmp_path / "map.csv"
    assert main(["map", "build", str(track), "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["track_points"] == 101
    assert result["invalid_points"] == 1
    assert result["position_outliers"] == 1
    assert result["altitude_outliers"] == 1
    assert result["held_altitude"] is False
    assert result["grade_min"] == pytest.approx(math.sin(math.atan(0.03)), abs=1e-4)
    assert main(["map", "build", str(track), "--out", str(out), "--held-altitude", "yes"]) == 0


# ---------------------------------------------------------------------- CSV files
def test_csv_round_trip(tmp_path: Path) -> None:
    lat, lon, alt = north_line(slope=0.03)
    alt = alt + 5.0 * np.sin(np.arange(lat.size) / 20.0)
    m = map_from_track(lat, lon, alt)[0]
    path = tmp_path / "map.csv"
    save_grade_map(path, m)
    lines = path.read_text().splitlines()
    assert lines[0] == "s_m,altitude_m,grade,lat_deg,lon_deg"  # built from a track
    assert len(lines) == len(m.s_m) + 1
    back = load_grade_map(path)
    assert back.lat_deg is not None and m.lat_deg is not None
    np.testing.assert_allclose(back.lat_deg, m.lat_deg, atol=5e-9)
    np.testing.assert_allclose(back.s_m, m.s_m, atol=5e-5)
    np.testing.assert_allclose(back.altitude_m, m.altitude_m, atol=5e-5)
    np.testing.assert_allclose(back.grade, m.grade, atol=5e-9)


def test_save_csv_keeps_close_samples_distinct(tmp_path: Path) -> None:
    m = GradeMap(np.array([0.0, 1e-6, 1.0]), np.zeros(3), np.zeros(3))
    save_grade_map(tmp_path / "close.csv", m)
    np.testing.assert_array_equal(load_grade_map(tmp_path / "close.csv").s_m, m.s_m)


def test_save_csv_unwritable(tmp_path: Path) -> None:
    m = GradeMap(np.array([0.0, 1.0]), np.zeros(2), np.zeros(2))
    with pytest.raises(InputError, match="nodir"):
        save_grade_map(tmp_path / "nodir" / "map.csv", m)


def test_load_csv_without_grade_nonuniform_and_extra_columns(tmp_path: Path) -> None:
    path = tmp_path / "profile.csv"
    path.write_text(
        "# comment line\nnote, ALTITUDE_M , S_M\nx,0.0,0\n\ny,1.0,10\nz,4.0,40\nw,4.5,50\n"
    )
    m = load_grade_map(path)
    np.testing.assert_array_equal(m.s_m, [0.0, 10.0, 40.0, 50.0])
    np.testing.assert_allclose(m.grade, np.gradient([0.0, 1.0, 4.0, 4.5], [0.0, 10.0, 40.0, 50.0]))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("s_m,altitude_m,grade\n0,1,0\n5,nan,0\n10,1,0\n", ":3: .*non-finite"),
        ("s_m,altitude_m,grade\n0,1,0\n5,1,0\n4,1,0\n", ":4: s_m must be strictly increasing"),
        ("s_m,altitude_m,grade\n0,1,0\n5,1,0\n5,1,0\n", ":4: s_m must be strictly increasing"),
        ("s_m,grade\n0,0\n5,0\n", "missing column 'altitude_m'"),
        ("altitude_m\n0\n5\n", "missing column 's_m'"),
        ("", "empty file"),
        ("\n\n# only a comment\n", "empty file"),
        ("s_m,altitude_m\n0,1\n", "at least 2 data rows"),
        ("s_m,altitude_m\n0,1\n5,abc\n", ":3: column 'altitude_m': 'abc' is not a number"),
        ("s_m,altitude_m\n0,1\n5\n", ":3: empty value in column 'altitude_m'"),
        ("s_m,altitude_m,grade\n0,1,0\n5,1,1.5\n", ":3: .*grade"),
        ('<?xml version="1.0"?>\n<gpx><trk/></gpx>\n', "missing column 's_m'"),
    ],
)
def test_load_csv_errors_name_file_and_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "broken_map.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as info:
        load_grade_map(path)
    assert "broken_map.csv" in str(info.value)


def test_load_csv_missing_binary_and_directory(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nothere\.csv: file not found"):
        load_grade_map(tmp_path / "nothere.csv")
    binary = tmp_path / "blob.csv"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00\x00")
    with pytest.raises(InputError, match=r"blob\.csv"):
        load_grade_map(binary)
    with pytest.raises(InputError, match="directory"):
        load_grade_map(tmp_path)


# ---------------------------------------------------------------------- GPX / CSV tracks
GPX11 = """<?xml version="1.0" encoding="UTF-8"?>
<gpx version="1.1" creator="test" xmlns="http://www.topografix.com/GPX/1/1">
  <wpt lat="1.0" lon="1.0"><ele>5</ele></wpt>
  <trk><trkseg>
    <trkpt lat="45.0" lon="7.0"><ele>100.0</ele><time>2020-01-01T00:00:00Z</time></trkpt>
    <trkpt lat="45.001" lon="7.0"><ele>101.0</ele></trkpt>
  </trkseg><trkseg>
    <trkpt lat="45.002" lon="7.0"></trkpt>
  </trkseg></trk>
  <trk><trkseg><trkpt lat="45.003" lon="7.0"><ele> 103.5 </ele></trkpt></trkseg></trk>
  <rte><rtept lat="0.0" lon="0.0"><ele>1</ele></rtept></rte>
</gpx>
"""


def test_load_track_gpx_segments_in_order(tmp_path: Path) -> None:
    path = tmp_path / "t.gpx"
    path.write_text(GPX11)
    lat, lon, alt = load_track(path)
    np.testing.assert_array_equal(lat, [45.0, 45.001, 45.002, 45.003])
    np.testing.assert_array_equal(lon, 7.0)
    np.testing.assert_array_equal(alt[[0, 1, 3]], [100.0, 101.0, 103.5])
    assert math.isnan(alt[2])
    m = build_map(path, smoothing_m=0.0)
    assert m.length_m == pytest.approx(5.0 * math.floor(3 * 0.001 * M_PER_DEG / 5.0))


def test_load_track_gpx_time_zones_extensions_and_bom(tmp_path: Path) -> None:
    """gpxpy reads what the hand-written reader skipped over: a time zone, Garmin's track
    point extension, a byte-order mark; GPX 1.0 too."""
    path = tmp_path / "garmin.gpx"
    path.write_bytes(
        b"\xef\xbb\xbf"
        b'<?xml version="1.0" encoding="UTF-8"?>\n'
        b'<gpx version="1.1" creator="t" xmlns="http://www.topografix.com/GPX/1/1" '
        b'xmlns:gpxtpx="http://www.garmin.com/xmlschemas/TrackPointExtension/v1">'
        b'<trk><trkseg><trkpt lat="45.0" lon="7.0"><ele>10</ele>'
        b"<time>2020-01-01T02:00:00+02:00</time><extensions><gpxtpx:TrackPointExtension>"
        b"<gpxtpx:hr>120</gpxtpx:hr></gpxtpx:TrackPointExtension></extensions></trkpt>"
        b'<trkpt lat="45.01" lon="7.0"><ele>11</ele><time>2020-01-01T00:00:10Z</time></trkpt>'
        b"</trkseg></trk></gpx>\n"
    )
    lat, _, alt = load_track(path)
    np.testing.assert_array_equal(lat, [45.0, 45.01])
    np.testing.assert_array_equal(alt, [10.0, 11.0])
    v10 = tmp_path / "v10.gpx"
    v10.write_text(
        '<gpx version="1.0" xmlns="http://www.topografix.com/GPX/1/0"><trk><trkseg>'
        '<trkpt lat="1" lon="2"><ele>3</ele><speed>4.5</speed></trkpt></trkseg></trk></gpx>'
    )
    assert [a.tolist() for a in load_track(v10)] == [[1.0], [2.0], [3.0]]


def test_load_track_gpx_routes_without_namespace(tmp_path: Path) -> None:
    path = tmp_path / "route.xml"
    path.write_text(
        '<gpx><rte><rtept lat="10" lon="20"><ele>1</ele></rtept>'
        '<rtept lat="10.01" lon="20"><ele>2</ele></rtept></rte></gpx>'
    )
    lat, _, alt = load_track(path)
    np.testing.assert_array_equal(lat, [10.0, 10.01])
    np.testing.assert_array_equal(alt, [1.0, 2.0])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('<gpx><wpt lat="1" lon="2"/></gpx>', "no track points"),
        ('<gpx><trk><trkseg><trkpt lat="1" lon="2"/></trkseg></trk></gpx>', "no track point has"),
        ('<gpx><trk><trkseg><trkpt lat="1"/></trkseg></trk></gpx>', "bad lat/lon"),
        (
            '<gpx><trk><trkseg><trkpt lat="1" lon="2"><ele>x</ele></trkpt></trkseg></trk></gpx>',
            "ele",
        ),
        ("<gpx><trk>", ":1: not a valid GPX"),
        ("<kml></kml>", "not a GPX file"),
    ],
)
def test_load_track_gpx_errors(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad_track.gpx"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as info:
        load_track(path)
    assert "bad_track.gpx" in str(info.value)
    assert "\n" not in str(info.value)


def test_load_track_gpx_names_the_point_gpxpy_refused(tmp_path: Path) -> None:
    """gpxpy's error names no point: the reader finds it (its kind and number)."""
    path = tmp_path / "t.gpx"
    path.write_text(
        '<gpx><trk><trkseg><trkpt lat="1" lon="2"><ele>1</ele></trkpt><trkpt lat="1"/>'
        '<trkpt lat="1" lon="2"><ele>x</ele></trkpt></trkseg></trk></gpx>'
    )
    with pytest.raises(InputError, match=r"t\.gpx: trkpt #2 has a missing or bad lat/lon"):
        load_track(path)
    path.write_text(
        '<gpx><rte><rtept lat="1" lon="2"><ele>1</ele></rtept>'
        '<rtept lat="1" lon="2"><ele>high</ele></rtept></rte></gpx>'
    )
    with pytest.raises(InputError, match=r"t\.gpx: rtept #2 has a bad <ele> value 'high'$"):
        load_track(path)


def test_load_track_csv_and_build_map(tmp_path: Path) -> None:
    lat, lon, alt = north_line(n=41, slope=0.02)
    path = tmp_path / "track.csv"
    rows = [f"{a:.9f},{b:.9f},x,{c:.3f}" for a, b, c in zip(lat, lon, alt, strict=True)]
    rows[5] = f"{lat[5]:.9f},{lon[5]:.9f},x,"
    path.write_text("Latitude,LON,name,Altitude\n" + "\n".join(rows) + "\n")
    lat2, _, alt2 = load_track(path)
    np.testing.assert_allclose(lat2, lat)
    assert math.isnan(alt2[5])
    m = build_map(path, smoothing_m=0.0)
    np.testing.assert_allclose(m.grade, math.sin(math.atan(0.02)), atol=1e-4)
    with pytest.raises(InputError, match="no altitude column"):
        (tmp_path / "noalt.csv").write_text("lat,lon\n1,2\n")
        load_track(tmp_path / "noalt.csv")
    with pytest.raises(InputError, match=r"gone\.gpx: file not found"):
        load_track(tmp_path / "gone.gpx")


def test_build_map_from_profiles_and_finished_maps(tmp_path: Path) -> None:
    raw = tmp_path / "raw.csv"
    raw.write_text("s_m,altitude_m\n0,0\n100,5\n200,10\n")
    m = build_map(raw, spacing_m=10.0)
    np.testing.assert_allclose(m.grade, 0.05)
    assert len(m.s_m) == 21
    done = tmp_path / "done.csv"
    save_grade_map(done, m)
    again = build_map(done, spacing_m=50.0, smoothing_m=500.0)  # loaded as is
    np.testing.assert_allclose(again.s_m, m.s_m)


# ---------------------------------------------------------------------- bundled and real data
def test_bundled_omaha_road() -> None:
    m = load_grade_map(ROADS / "omaha_nds15.csv")
    assert m.length_m == pytest.approx(15850.0)
    np.testing.assert_allclose(np.diff(m.s_m), 5.0)
    s = np.arange(m.s_min, m.s_max - 100.0, 5.0)
    g100 = (m.altitude_at(s + 100.0) - m.altitude_at(s)) / 100.0
    assert -0.07 < np.percentile(g100, 5) < -0.05
    assert 0.06 < np.percentile(g100, 95) < 0.08
    assert np.max(np.abs(m.grade)) < 0.16
    assert np.max(np.abs(np.diff(m.grade))) < 0.03  # no spikes between 5 m samples


def test_bundled_omaha_road_regenerates_from_source() -> None:
    src = needs_shared("roads", "driveplotr", "nds_drive15.csv")
    lat, lon, alt = load_track(src)
    assert lat.size == 1818
    # built on the mean sphere (as the bundled file was: it is kept, see its README.md)
    m, report = map_from_track(lat, lon, alt, spacing_m=5.0, smoothing_m=200.0, distance="sphere")
    # a clean track: none of the real-track repairs applies, the map is the one bundled
    assert (report.invalid_points, report.position_outliers, report.standstills) == (0, 0, 0)
    assert (report.held_altitude, report.altitude_outliers) == (False, 0)
    bundled = load_grade_map(ROADS / "omaha_nds15.csv")
    np.testing.assert_allclose(m.s_m, bundled.s_m)
    np.testing.assert_allclose(m.altitude_m, bundled.altitude_m, atol=1e-4)
    np.testing.assert_allclose(m.grade, bundled.grade, atol=1e-7)
    gpx = load_track(src.with_suffix(".gpx"))
    np.testing.assert_allclose(gpx[0], lat)
    np.testing.assert_allclose(gpx[2], alt)


def test_bundled_omaha_road_on_wgs84_is_longer_by_the_sphere_error() -> None:
    """The default (WGS84) build of the bundled road: 20 m (0.13 %) longer than the bundled
    file, which was built on the mean sphere and is kept as it is (its README.md)."""
    src = needs_shared("roads", "driveplotr", "nds_drive15.csv")
    lat, lon, alt = load_track(src)
    wgs84 = map_from_track(lat, lon, alt, spacing_m=5.0, smoothing_m=200.0)[0]
    bundled = load_grade_map(ROADS / "omaha_nds15.csv")
    assert (bundled.length_m, wgs84.length_m) == (15850.0, 15870.0)
    horizontal = np.sum(geodesic_m(lat[:-1], lon[:-1], lat[1:], lon[1:]))
    sphere = np.sum(haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:]))
    assert 100.0 * (sphere / horizontal - 1.0) == pytest.approx(-0.131, abs=0.001)


SHARED_TRACKS = [
    ("roads", "driveplotr", "nds_drive15.csv"),
    ("gpx", "cerknicko-jezero.gpx"),
    ("gpx", "korita-zbevnica.gpx"),
    ("gpx", "track_with_speed.gpx"),
]


@pytest.mark.parametrize("parts", SHARED_TRACKS, ids=lambda p: p[-1])
def test_horizontal_distance_is_geographiclibs_on_real_tracks(parts: tuple[str, ...]) -> None:
    lat, lon, _ = load_track(needs_shared(*parts))
    d = geodesic_m(lat[:-1], lon[:-1], lat[1:], lon[1:])
    oracle = [
        Geodesic.WGS84.Inverse(lat[i], lon[i], lat[i + 1], lon[i + 1])["s12"]
        for i in range(lat.size - 1)
    ]
    np.testing.assert_allclose(d, oracle, rtol=0.0, atol=1e-3)
    assert abs(np.sum(d) - np.sum(oracle)) < 1e-3


def test_flat_east_west_track_builds_its_geodesic_length() -> None:
    """10 km due east at 37.7 N: the map is within 0.02 % of the WGS84 distance (the mean
    sphere's was 0.244 % short); the sphere is still there on request."""
    lat, lon, alt = east_line()
    # the track follows the parallel: its length is the sum of its 10 m geodesic steps
    geodesic = float(np.sum(geodesic_m(lat[:-1], lon[:-1], lat[1:], lon[1:])))
    assert geodesic == pytest.approx(10_000.0, abs=1e-3)
    m = map_from_track(lat, lon, alt, spacing_m=1.0, smoothing_m=0.0)[0]
    assert abs(m.length_m / geodesic - 1.0) < 2e-4
    sphere = map_from_track(lat, lon, alt, spacing_m=1.0, smoothing_m=0.0, distance="sphere")[0]
    assert 100.0 * (sphere.length_m / geodesic - 1.0) == pytest.approx(-0.244, abs=0.01)
    with pytest.raises(InputError, match="distance must be one of wgs84, sphere, got 'flat'"):
        map_from_track(lat, lon, alt, distance="flat")


def test_geodesic_meridian_degree_and_shapes() -> None:
    # the meridian degree at 45 N on WGS84 (111.132 km; the sphere's 111.195 km)
    assert geodesic_m(44.5, 7.0, 45.5, 7.0) == pytest.approx(111132.0, abs=1.0)
    np.testing.assert_array_equal(geodesic_m([1.0, 2.0], 3.0, [1.0, 2.0], 3.0), [0.0, 0.0])
    assert geodesic_m([[0.0]], [0.0], [0.0], [1.0]).shape == (1, 1)


def test_real_gpx_multi_track() -> None:
    path = needs_shared("gpx", "cerknicko-jezero.gpx")
    lat, lon, alt = load_track(path)
    assert lat.size == 296  # the track points of all 8 tracks, not the waypoints
    assert (lat[0], lon[0]) == (45.772175035, 14.357659249)
    assert np.all(np.isfinite(alt))
    assert np.all((lat > 45.7) & (lat < 45.8) & (lon > 14.28) & (lon < 14.38))
    m = build_map(path)
    assert m.length_m > 1000.0
    assert np.max(np.abs(m.grade)) <= 0.3


def test_real_gpx_points_without_timestamps() -> None:
    path = needs_shared("gpx", "korita-zbevnica.gpx")
    lat, _, alt = load_track(path)
    assert lat.size == 871
    assert np.all(np.isfinite(alt))
    assert alt[0] == pytest.approx(733.623291)
    m = build_map(path, smoothing_m=100.0)
    assert m.length_m > 1000.0


def test_real_gpx_10_with_speed_tag() -> None:
    path = needs_shared("gpx", "track_with_speed.gpx")
    lat, lon, alt = load_track(path)
    np.testing.assert_allclose(lat, [52.330848, 52.330951, 52.331014])
    np.testing.assert_allclose(alt, [48.962041, 58.166437, 53.381747])
    assert np.all(lon > 5.54)


TWIZY_DRIVES = sorted(p.name for p in (SHARED_DATA / "roads" / "rsk-twizy").glob("T*.csv"))


@pytest.mark.parametrize("name", TWIZY_DRIVES or ["(no Twizy drive in the shared data)"])
def test_real_twizy_drives_build_plausible_maps(name: str) -> None:
    """Every Twizy drive (1 Hz rows, a GPS fix every 12-14 s, held 1 m altitudes, -111 m
    "no fix" altitudes, corrupt coordinates) builds with the smoothing of the bundled road
    (200 m: the fixes are 100-150 m apart, a 50 m window cannot smooth between them).

    Bounds: the grade never reaches the 0.3 clip (the builder as shipped reached it on 6 of
    the 13 drives and failed these bounds on 10).  The 100 m grade (the planner's scale) has
    p5 and p95 between 2 and 8 % in magnitude, as a hilly city (Rabat: 0-160 m) and the real
    Omaha road (-6/+7 %) have: neither flattened nor steeper than urban roads are built; at
    most 1 % of the road is steeper than 12 %.  No -111 m reaches the map, the length stays
    within the drives' 14-61 km and at most 5 % of the readings are rejected.
    """
    path = needs_shared("roads", "rsk-twizy", name)
    m, report = build_map_report(path, smoothing_m=200.0)
    assert report.held_altitude
    assert np.max(np.abs(m.grade)) < MAX_ABS_GRADE
    s = np.arange(m.s_min, m.s_max - 100.0, 5.0)
    g100 = (m.altitude_at(s + 100.0) - m.altitude_at(s)) / 100.0
    assert -0.08 < np.percentile(g100, 5) < -0.02
    assert 0.02 < np.percentile(g100, 95) < 0.08
    assert np.percentile(np.abs(g100), 99) < 0.12
    assert m.altitude_m.min() > -10.0
    assert 14e3 < m.length_m < 62e3
    assert report.altitude_outliers <= report.altitude_readings // 20


def test_real_twizy_outliers_and_corrupt_coordinates_are_counted() -> None:
    """The -111 m runs of T1_06_30_2021_1 (one) and _2 (two) are rejected; _2's four rows
    at latitude 0 and T3_06_07_2021's three at longitude 1555.6 are dropped and counted."""
    one = needs_shared("roads", "rsk-twizy", "T1_06_30_2021_1.csv")
    lat, lon, alt = load_track(one)
    _, report = map_from_track(lat, lon, alt)
    assert np.count_nonzero(alt == -111.0) == 40
    assert report.altitude_outliers >= 1
    _, report = build_map_report(one.with_name("T1_06_30_2021_2.csv"))
    assert report.position_outliers == 4
    assert report.altitude_outliers >= 2
    _, report = build_map_report(one.with_name("T3_06_07_2021.csv"))
    assert report.invalid_points == 3


def test_scalar_lookup_is_grade_at_and_dgrade_ds_at_bit_for_bit() -> None:
    """The EKF's scalar lookup gives exactly the numpy lookups' numbers: random positions,
    every node, both ends, just outside, NaN."""
    import math

    from vehicle_stack.maps.grade_map import GradeMap

    rng = np.random.default_rng(3)
    s = np.cumsum(rng.uniform(0.5, 20.0, 400))
    gm = GradeMap(s, rng.normal(size=s.size), rng.uniform(-0.1, 0.1, s.size))
    lo, hi = gm.s_min, gm.s_max
    xs = [*rng.uniform(lo - 30, hi + 30, 20000).tolist(), *s.tolist(), lo, hi, lo - 1e-9, hi + 1e-9]
    for x in xs:
        assert gm.grade_and_slope_at(x) == (float(gm.grade_at(x)), float(gm.dgrade_ds_at(x)))
    assert all(math.isnan(v) for v in gm.grade_and_slope_at(math.nan))


def test_the_lookup_imports_neither_the_builder_nor_file_reading() -> None:
    """The estimator's map lookup is pure numpy: importing it loads no scipy (the
    builder's smoothing), no builder or track reader, no CSV/XML and no vehicle_stack.io."""
    import subprocess
    import sys

    code = "import sys, vehicle_stack.maps.grade_map; print(' '.join(sys.modules))"
    loaded = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    banned = {"scipy", "csv", "xml", "can", "zenoh", "mcap", "vehicle_stack.io"}
    banned |= {"vehicle_stack.maps.builder", "vehicle_stack.maps.tracks"}
    assert "vehicle_stack.maps.grade_map" in loaded

    def packages(m: str) -> set[str]:  # the module and the packages it is in
        parts = m.split(".")
        return {".".join(parts[: k + 1]) for k in range(len(parts))}

    assert [m for m in loaded if packages(m) & banned] == []
