"""Prior road-grade map p(s): the lookup the estimator and the planner use.

The paper localizes the vehicle along a known road by comparing the measured road grade with
a prior map ``p(s)``: ``p`` is the sine of the road slope angle and ``s`` the distance travelled
*along the road* (not the horizontal distance).  Since ``dz/ds = sin(slope)`` when ``s`` is
measured along the road, the grade is simply the derivative of the altitude profile.

:class:`GradeMap` holds the samples and evaluates them (grade, its derivative and altitude
at ``s``).  Pure numpy: building a map is :mod:`vehicle_stack.maps.builder`, its file
:mod:`vehicle_stack.io.map_files`.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np
import numpy.typing as npt

from vehicle_stack.errors import InputError

FloatArray = npt.NDArray[np.float64]

_ARRAYS = ("s_m", "altitude_m", "grade")


@dataclass(frozen=True, eq=False)
class GradeMap:
    """Prior road-grade map p(s) of the paper (Localization: Road Grade Map Generation).

    ``s_m`` is the distance along the road (strictly increasing, m), ``altitude_m`` the altitude
    (m) and ``grade`` the road grade ``sin(slope angle) = d altitude / d s``.  Between samples
    the grade and the altitude are interpolated linearly; outside ``[s_min, s_max]`` they are
    held at the end values.  The arrays are stored as read-only float64 copies.

    ``eq=False``: two maps compare by identity (element-wise array comparison has no single
    truth value); compare the arrays explicitly when needed.
    """

    s_m: FloatArray
    altitude_m: FloatArray
    grade: FloatArray
    # where the samples are (WGS84, degrees), when the map was built from a GPS track: the
    # polyline a GNSS reference is projected onto (maps/projection.py); the lookup ignores it
    lat_deg: FloatArray | None = None
    lon_deg: FloatArray | None = None
    _dgrade: FloatArray = field(init=False, repr=False)
    # the same numbers as Python lists, for scalar lookups (grade_and_slope_at)
    _lists: tuple[list[float], list[float], list[float]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        arrays: dict[str, FloatArray] = {}
        for name in _ARRAYS:
            value = getattr(self, name)
            try:
                arr = np.array(value, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InputError(f"grade map: {name} is not numeric ({exc})") from None
            if arr.ndim != 1:
                raise InputError(f"grade map: {name} must be 1-D, got shape {arr.shape}")
            arrays[name] = arr
        s, z, p = arrays["s_m"], arrays["altitude_m"], arrays["grade"]
        if not len(s) == len(z) == len(p):
            raise InputError(
                f"grade map: s_m, altitude_m and grade differ in length "
                f"({len(s)}, {len(z)}, {len(p)})"
            )
        if len(s) < 2:
            raise InputError(f"grade map: needs at least 2 samples, got {len(s)}")
        for name, arr in arrays.items():
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise InputError(
                    f"grade map: {name} has {bad.size} non-finite value(s), first at index {bad[0]}"
                )
        ds = np.diff(s)
        bad = np.flatnonzero(ds <= 0.0)
        if bad.size:
            i = int(bad[0]) + 1
            raise InputError(
                f"grade map: s_m must be strictly increasing, s_m[{i}]={float(s[i])} <= "
                f"s_m[{i - 1}]={float(s[i - 1])}"
            )
        bad = np.flatnonzero(np.abs(p) >= 1.0)
        if bad.size:
            i = int(bad[0])
            raise InputError(
                "grade map: |grade| must be < 1 (grade = sin of the slope), "
                f"grade[{i}]={float(p[i])}"
            )
        dgrade = np.diff(p) / ds
        arrays.update(self._positions(len(s)))
        for name, arr in (*arrays.items(), ("_dgrade", dgrade)):
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "_lists", (s.tolist(), p.tolist(), dgrade.tolist()))

    def _positions(self, n: int) -> dict[str, FloatArray]:
        """``lat_deg`` and ``lon_deg`` checked: both or neither, one per sample, finite."""
        if self.lat_deg is None and self.lon_deg is None:
            return {}
        if self.lat_deg is None or self.lon_deg is None:
            raise InputError("grade map: lat_deg and lon_deg go together")
        out = {}
        named = (("lat_deg", self.lat_deg, 90.0), ("lon_deg", self.lon_deg, 180.0))
        for name, value, limit in named:
            arr = np.array(value, dtype=np.float64)
            if arr.shape != (n,):
                raise InputError(f"grade map: {name} must have one value per sample ({n})")
            bad = np.flatnonzero(~(np.abs(arr) <= limit))
            if bad.size:
                i = int(bad[0])
                raise InputError(f"grade map: {name}[{i}]={float(arr[i])} is out of range")
            out[name] = arr
        return out

    @property
    def has_positions(self) -> bool:
        """The map knows where its samples are (``lat_deg``, ``lon_deg``)."""
        return self.lat_deg is not None

    # ------------------------------------------------------------------ properties
    @property
    def s_min(self) -> float:
        """First distance of the map (m)."""
        return float(self.s_m[0])

    @property
    def s_max(self) -> float:
        """Last distance of the map (m)."""
        return float(self.s_m[-1])

    @property
    def length_m(self) -> float:
        """Length of road covered by the map (m)."""
        return self.s_max - self.s_min

    # ------------------------------------------------------------------ evaluation
    @overload
    def grade_at(self, s: float) -> float: ...
    @overload
    def grade_at(self, s: npt.NDArray[np.floating[Any] | np.integer[Any]]) -> FloatArray: ...
    @overload
    def grade_at(self, s: npt.ArrayLike) -> float | FloatArray: ...
    def grade_at(self, s: npt.ArrayLike) -> float | FloatArray:
        """Grade p(s), linear between samples, clamped to the end values outside the map."""
        return _scalar_or_array(np.interp(np.asarray(s, np.float64), self.s_m, self.grade), s)

    def grade_and_slope_at(self, s: float) -> tuple[float, float]:
        """p(s) and dp/ds at one position: exactly ``grade_at`` and ``dgrade_ds_at`` (the
        arithmetic of np.interp: slope (p1 - p0) / (s1 - s0) times (s - s0) plus p0, the
        node's own value at a node), without numpy's per-call cost on one float, for the
        EKF's two lookups per step. NaN in, NaN out."""
        xs, ps, dps = self._lists
        s = float(s)
        if s != s:
            return math.nan, math.nan
        j = bisect.bisect_right(xs, s) - 1
        if j < 0:
            return ps[0], 0.0
        last = len(xs) - 1
        if j >= last:
            return ps[last], (dps[last - 1] if s == xs[last] else 0.0)
        x0 = xs[j]
        if s == x0:
            return ps[j], dps[j]
        p0 = ps[j]
        return (ps[j + 1] - p0) / (xs[j + 1] - x0) * (s - x0) + p0, dps[j]

    @overload
    def dgrade_ds_at(self, s: float) -> float: ...
    @overload
    def dgrade_ds_at(self, s: npt.NDArray[np.floating[Any] | np.integer[Any]]) -> FloatArray: ...
    @overload
    def dgrade_ds_at(self, s: npt.ArrayLike) -> float | FloatArray: ...
    def dgrade_ds_at(self, s: npt.ArrayLike) -> float | FloatArray:
        """dp/ds (1/m): slope of the segment containing ``s``; 0 outside ``[s_min, s_max]``.

        At a sample the segment to its right is used (the last segment at ``s_max``).  NaN in,
        NaN out.
        """
        s_arr = np.asarray(s, dtype=np.float64)
        idx = np.clip(np.searchsorted(self.s_m, s_arr, side="right") - 1, 0, len(self._dgrade) - 1)
        inside = (s_arr >= self.s_m[0]) & (s_arr <= self.s_m[-1])
        out = np.where(inside, self._dgrade[idx], 0.0)
        out = np.where(np.isnan(s_arr), np.nan, out)
        return _scalar_or_array(out, s)

    @overload
    def altitude_at(self, s: float) -> float: ...
    @overload
    def altitude_at(self, s: npt.NDArray[np.floating[Any] | np.integer[Any]]) -> FloatArray: ...
    @overload
    def altitude_at(self, s: npt.ArrayLike) -> float | FloatArray: ...
    def altitude_at(self, s: npt.ArrayLike) -> float | FloatArray:
        """Altitude (m), linear between samples, clamped to the end values outside the map."""
        return _scalar_or_array(np.interp(np.asarray(s, np.float64), self.s_m, self.altitude_m), s)

    def contains(self, s: float) -> bool:
        """True when ``s`` lies in ``[s_min, s_max]``."""
        return bool(self.s_min <= s <= self.s_max)


def _scalar_or_array(value: npt.ArrayLike, like: npt.ArrayLike) -> float | FloatArray:
    """A float for a scalar query, an array for an array (an ndarray, even 0-d, or a list)."""
    arr = np.asarray(value, dtype=np.float64)
    if np.ndim(like) == 0 and not isinstance(like, np.ndarray):
        return float(arr)
    return arr
