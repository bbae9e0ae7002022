"""GNSS positions onto the map's own s (``maps/projection.py``), the map's lat/lon columns
(``map build`` writes them) and the tangent plane (``maps/geodesy.enu_m``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic

from vehicle_stack.errors import InputError
from vehicle_stack.io.map_files import load_grade_map, save_grade_map
from vehicle_stack.maps.builder import build_map_report, map_from_track
from vehicle_stack.maps.geodesy import enu_m, geodesic_m
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.maps.projection import MapProjection

LAT0, LON0 = 56.1, 10.2


def walk(legs: list[tuple[float, float]], step_m: float = 5.0) -> tuple[np.ndarray, ...]:
    """Points every step_m along geodesic legs (azimuth deg, length m) from LAT0, LON0: the
    distance along the path, latitude, longitude."""
    lat, lon, s = [LAT0], [LON0], [0.0]
    for azimuth, length in legs:
        for _ in range(round(length / step_m)):
            g = Geodesic.WGS84.Direct(lat[-1], lon[-1], azimuth, step_m)
            lat.append(g["lat2"])
            lon.append(g["lon2"])
            s.append(s[-1] + step_m)
    return np.array(s), np.array(lat), np.array(lon)


def offset(lat: float, lon: float, azimuth: float, d: float) -> tuple[float, float]:
    g = Geodesic.WGS84.Direct(lat, lon, azimuth, d)
    return g["lat2"], g["lon2"]


def test_the_tangent_plane_keeps_geodesic_distances_over_10_km() -> None:
    lat = np.array([56.0, 56.05, 56.09])
    lon = np.array([10.1, 10.25, 10.05])
    e, n = enu_m(lat, lon, 56.05, 10.15)
    plane = np.hypot(np.diff(e), np.diff(n))
    assert plane == pytest.approx(geodesic_m(lat[:-1], lon[:-1], lat[1:], lon[1:]), rel=2e-5)
    e0, n0 = enu_m(56.05, 10.15, 56.05, 10.15)
    assert abs(float(e0)) < 1e-6 and abs(float(n0)) < 1e-6


def test_a_position_goes_to_the_along_track_s_and_its_cross_track_distance() -> None:
    # 1 km north, then 1 km east: the map's s is 1.02 times the horizontal (a slope)
    s, lat, lon = walk([(0.0, 1000.0), (90.0, 1000.0)])
    proj = MapProjection(1.02 * s, lat, lon)
    on = proj.project(*offset(*offset(LAT0, LON0, 0.0, 512.5), 90.0, 7.0))
    assert on.s_m == pytest.approx(1.02 * 512.5, abs=0.02)
    assert on.cross_track_m == pytest.approx(7.0, abs=0.01)
    corner = proj.project(*offset(*offset(LAT0, LON0, 0.0, 1000.0), 90.0, 300.0))
    assert corner.s_m == pytest.approx(1.02 * 1300.0, abs=0.02)  # along, not straight-line
    assert on.beyond_end_m == 0.0 and on.on_map(30.0) and not on.on_map(5.0)
    # 20 m before the map's start, on the road's line: near its end, but off the map
    before = proj.project(*offset(LAT0, LON0, 180.0, 20.0))
    assert before.s_m == 0.0 and before.cross_track_m == pytest.approx(20.0, abs=0.01)
    assert before.beyond_end_m == pytest.approx(20.0, abs=0.01) and not before.on_map(30.0)
    jitter = proj.project(*offset(LAT0, LON0, 180.0, 0.5))  # GNSS noise at the start
    assert jitter.on_map(30.0)


def test_continuity_keeps_a_hairpin_s_return_leg_where_the_road_passes_near_itself() -> None:
    # up 1 km north, a 20 m turn east, back south 20 m beside the way up
    s, lat, lon = walk([(0.0, 1000.0), (90.0, 20.0), (180.0, 1000.0)])
    proj = MapProjection(s, lat, lon)
    # on the way back at 500 m from the start, 12 m towards the way up (8 m from it)
    fix = offset(*offset(*offset(LAT0, LON0, 0.0, 500.0), 90.0, 20.0), 270.0, 12.0)
    alone = proj.project(*fix)
    assert alone.s_m == pytest.approx(500.0, abs=0.05)  # nearest: the way up
    after = proj.project(*fix, near_s=1515.0, dt_s=1.0, max_cross_m=30.0)
    assert after.s_m == pytest.approx(1520.0, abs=0.05)  # the way back, 12 m off it
    assert after.cross_track_m == pytest.approx(12.0, abs=0.01)
    # nothing near the previous s within 30 m: the whole map is searched
    far = proj.project(*fix, near_s=100.0, dt_s=1.0, max_cross_m=30.0)
    assert far.s_m == pytest.approx(500.0, abs=0.05)


def test_a_projection_needs_finite_positions_of_two_points() -> None:
    with pytest.raises(InputError, match="at least 2 points"):
        MapProjection([0.0], [LAT0], [LON0])
    with pytest.raises(InputError, match="non-finite"):
        MapProjection([0.0, 1.0], [LAT0, math.nan], [LON0, LON0])


def test_map_build_writes_lat_lon_columns_the_lookup_ignores(tmp_path: Path) -> None:
    s, lat, lon = walk([(30.0, 2000.0)], step_m=10.0)
    alt = 100.0 + 0.02 * s
    track = tmp_path / "track.csv"
    rows = [
        f"{1.6e9 + k:.3f},{a:.8f},{o:.8f},{z:.2f}"
        for k, (a, o, z) in enumerate(zip(lat, lon, alt, strict=True))
    ]
    track.write_text("t_s,lat_deg,lon_deg,alt_m\n" + "\n".join(rows) + "\n")
    gm, report = build_map_report(track)
    assert report.points == len(s) and gm.has_positions
    out = tmp_path / "map.csv"
    save_grade_map(out, gm)
    assert out.read_text().splitlines()[0] == "s_m,altitude_m,grade,lat_deg,lon_deg"
    back = load_grade_map(out)
    assert back.lat_deg is not None and back.lon_deg is not None
    assert back.lat_deg[0] == pytest.approx(LAT0, abs=1e-8)
    assert float(back.grade_at(1000.0)) == pytest.approx(0.02, abs=1e-3)
    # each sample sits where the track is at its s: a fix on the track projects to its s
    proj = MapProjection(back.s_m, back.lat_deg, back.lon_deg)
    along = math.hypot(1000.0, 0.02 * 1000.0)  # the map's s runs along the slope
    assert proj.project(*offset(LAT0, LON0, 30.0, 1000.0)).s_m == pytest.approx(along, abs=0.05)


def test_maps_without_positions_stay_as_they_are(tmp_path: Path) -> None:
    plain = GradeMap(np.array([0.0, 5.0]), np.zeros(2), np.zeros(2))
    assert not plain.has_positions
    out = tmp_path / "map.csv"
    save_grade_map(out, plain)
    assert out.read_text().splitlines()[0] == "s_m,altitude_m,grade"
    with pytest.raises(InputError, match="lat_deg and lon_deg go together"):
        GradeMap(np.array([0.0, 5.0]), np.zeros(2), np.zeros(2), np.zeros(2))
    with pytest.raises(InputError, match="lat_deg must have one value per sample"):
        GradeMap(np.array([0.0, 5.0]), np.zeros(2), np.zeros(2), np.zeros(3), np.zeros(2))
    with pytest.raises(InputError, match=r"lon_deg\[1\]=200.0 is out of range"):
        GradeMap(np.array([0.0, 5.0]), np.zeros(2), np.zeros(2), np.zeros(2), np.array([0, 200.0]))
    half = tmp_path / "half.csv"
    half.write_text("s_m,altitude_m,lat_deg\n0,0,56\n5,0,56\n")
    with pytest.raises(InputError, match="missing column 'lon_deg'"):
        load_grade_map(half)


def test_map_from_track_positions_follow_the_track() -> None:
    s, lat, lon = walk([(0.0, 500.0), (45.0, 500.0)])
    gm, _ = map_from_track(lat, lon, np.full(len(s), 50.0))
    assert gm.lat_deg is not None and gm.lon_deg is not None
    assert (gm.lat_deg[0], gm.lon_deg[0]) == pytest.approx((LAT0, LON0), abs=1e-9)
    corner = MapProjection(gm.s_m, gm.lat_deg, gm.lon_deg).project(lat[100], lon[100])
    assert corner.cross_track_m < 0.01 and corner.s_m == pytest.approx(s[100], abs=0.01)
