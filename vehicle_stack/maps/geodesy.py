"""Distances on the Earth for the map builder: the WGS84 ellipsoid's geodesic (the
along-track distance of a map) and the haversine on the mean sphere (the track repairs'
tolerances, and how the bundled maps were built)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from vehicle_stack.maps.grade_map import FloatArray

#: WGS84 mean Earth radius (m), used by the haversine distance (the tolerances of the
#: track repairs; the along-track distance is on the ellipsoid, :func:`geodesic_m`).
EARTH_RADIUS_M = 6371008.8


def haversine_m(
    lat1_deg: npt.ArrayLike,
    lon1_deg: npt.ArrayLike,
    lat2_deg: npt.ArrayLike,
    lon2_deg: npt.ArrayLike,
) -> FloatArray:
    """Great-circle distance (m) on the WGS84 mean sphere, element-wise."""
    return haversine_rad(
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


def haversine_rad(
    lat1: FloatArray, lon1: FloatArray, lat2: FloatArray, lon2: FloatArray
) -> FloatArray:
    """:func:`haversine_m` of angles in radians."""
    a = (
        np.sin((lat2 - lat1) / 2.0) ** 2
        + np.cos(lat1) * np.cos(lat2) * np.sin((lon2 - lon1) / 2.0) ** 2
    )
    d: FloatArray = 2.0 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))
    return d


#: WGS84 semi-major axis (m) and flattening: the ellipsoid of :func:`enu_m`.
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563


def enu_m(
    lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, lat0_deg: float, lon0_deg: float
) -> tuple[FloatArray, FloatArray]:
    """East and north (m) of points on the WGS84 ellipsoid (at zero height) in the local
    tangent plane at ``lat0_deg, lon0_deg``: geodetic to ECEF, then rotated to ENU (the
    up component dropped).  Over a few tens of km the plane's distances are the
    ellipsoid's to a fraction of a millimetre a metre (the curvature drops the points
    below the plane, not along it)."""
    e2 = WGS84_F * (2.0 - WGS84_F)

    def ecef(lat: FloatArray, lon: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        n = WGS84_A_M / np.sqrt(1.0 - e2 * np.sin(lat) ** 2)
        return (
            n * np.cos(lat) * np.cos(lon),
            n * np.cos(lat) * np.sin(lon),
            n * (1.0 - e2) * np.sin(lat),
        )

    lat, lon = np.radians(np.asarray(lat_deg, float)), np.radians(np.asarray(lon_deg, float))
    lat0, lon0 = np.radians(np.float64(lat0_deg)), np.radians(np.float64(lon0_deg))
    x, y, z = ecef(lat, lon)
    x0, y0, z0 = ecef(lat0, lon0)
    dx, dy, dz = x - x0, y - y0, z - z0
    east = -np.sin(lon0) * dx + np.cos(lon0) * dy
    north = -np.sin(lat0) * np.cos(lon0) * dx - np.sin(lat0) * np.sin(lon0) * dy + np.cos(lat0) * dz
    return np.asarray(east, dtype=float), np.asarray(north, dtype=float)
