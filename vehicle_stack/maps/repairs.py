"""The map builder's repairs of real GPS tracks (:func:`vehicle_stack.maps.builder.map_from_track`):
corrupt coordinates, standstills, a held altitude, altitude readings no road can join.

Each function takes the track's arrays and returns what to keep or merge; none reads a file.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from vehicle_stack.maps.geodesy import EARTH_RADIUS_M, haversine_m, haversine_rad
from vehicle_stack.maps.grade_map import FloatArray

#: Grades are clipped to this magnitude by :func:`map_from_altitude` (30 % is steeper than
#: any public road a car is driven on; larger values are GPS altitude artefacts).
MAX_ABS_GRADE = 0.3
#: Altitude readings may disagree by this much beyond what the road's grade explains (GPS
#: altitude noise between nearby fixes); a larger disagreement is physically impossible.
ALTITUDE_TOLERANCE_M = 5.0
#: A held altitude is assumed when at least this share of the moving steps repeat the altitude.
HELD_REPEAT_SHARE = 0.5
#: A jump between fixes longer than this many times the distance a car covers meanwhile (the
#: typical step per fix) is not driven: corrupt coordinates, see :func:`map_from_track`.
POSITION_SPIKE_STEPS = 100.0
#: Following a break in the altitude as an offset (two recordings joined at different levels)
#: costs as much as rejecting this many readings, see :func:`map_from_track`.
OFFSET_COST = 100


def position_spikes(lat: FloatArray, lon: FloatArray) -> npt.NDArray[np.bool_]:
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


def is_held(point: npt.NDArray[np.intp], alt: FloatArray) -> bool:
    """True when at least ``HELD_REPEAT_SHARE`` of the steps from one kept point to the next
    repeat the altitude (``point``: the kept point of each point)."""
    moving = np.diff(point) > 0
    if not np.any(moving):
        return False
    return bool(np.mean(alt[1:][moving] == alt[:-1][moving]) >= HELD_REPEAT_SHARE)


class Places(NamedTuple):
    """Runs of kept points taken as one place (``of_point``: the place of each kept point),
    which of them merge their altitude readings, and the median altitude of each."""

    of_point: npt.NDArray[np.intp]
    merged: npt.NDArray[np.bool_]
    median: FloatArray


def places(
    lat_k: FloatArray,
    lon_k: FloatArray,
    point: npt.NDArray[np.intp],
    alt: FloatArray,
    radius_m: float,
) -> Places:
    """Places: runs of kept points within ``radius_m`` of the run's first one (a standing
    car's cloud of positions; ``lat_k``/``lon_k``: the kept points).  A place merges when the
    altitudes of its points (``point``: the kept point of each point) spread more than a road
    could rise across it, ``MAX_ABS_GRADE * 2 * reach + ALTITUDE_TOLERANCE_M`` with ``reach``
    the farthest point from the first (the distance summed over the jitter would count the
    cloud as road).  The median is over all its points, so the time spent standing does not
    matter."""
    of_point = np.cumsum(keep_moving(np.radians(lat_k), np.radians(lon_k), radius_m)) - 1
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
    return Places(of_point, merged, median)


def consistent_readings(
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
    ``OFFSET_COST`` readings: an offset is kept rather than losing a side of it that has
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
    units ending up to ``OFFSET_COST`` readings before it (rejecting more costs more than an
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
        while last_l[lo] < fs - 1 - OFFSET_COST:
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
                offset = (float(rejected[s - 1]) + OFFSET_COST, float(climb[s - 1]) + dz_p, s - 1)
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


def keep_moving(lat_rad: FloatArray, lon_rad: FloatArray, min_m: float) -> npt.NDArray[np.bool_]:
    """Mask of the points at least ``min_m`` from the previously kept point (first kept).

    Sequential by nature (which point is "last kept" depends on the earlier decisions), so a
    plain loop; consecutive points already farther apart than ``min_m`` from their predecessor
    *and* whose predecessor was kept need no distance computation, which is the common case.
    """
    n = len(lat_rad)
    step = haversine_rad(lat_rad[:-1], lon_rad[:-1], lat_rad[1:], lon_rad[1:])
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
