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
