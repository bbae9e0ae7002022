"""Grade-profile matching: position fixes from the shape of the road (beyond the paper).

The EKF's inclination update is a local, linearized use of the map: it sees one grade
value at a time, and the same accelerometer and wheel information also reaches the filter
through its process model and speed updates. Terrain-referenced navigation instead
compares a whole stretch: the inclination measured over the last ``window_m`` of odometer
distance is slid along the map, and the shift with the least squared difference is a
position fix. Means are removed from both profiles, so an accelerometer bias does not
move the fix, and by default (``detrend``) so are their linear trends over the window:
the error of a map from elevation data is smooth over a kilometre and more, so over one
window it is mostly an offset and a tilt of the grade, as a linearly drifting
accelerometer bias (the paper's b t) is (on 20 seeds of the hilly drive, with the
fix-error state of the odometry filter: mean RMSE 3.6 m, against 4.8 m without the
trend removed). On an exact map (the paper's simulation) the tilt is real road, the
long hills' shape: there ``detrend = false`` (RMSE 0.33 against 0.82 m).
Its variance comes from the least-squares fit (residual variance over the profile's
slope energy), inflated by n / n_eff for the residuals' own correlation along the road
(a map error is smooth over hundreds of metres: 200 residuals may be worth a handful of
independent ones), and never below what the map's stated accuracy allows. An ambiguous
match (a second minimum almost as good), a minimum at the edge of the search or a
featureless stretch gives no fix at all.
Pure numpy: arrays in, a fix out.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from vehicle_stack.maps.grade_map import GradeMap

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class MatchConfig:
    window_m: float = 800.0  # odometer distance compared with the map
    spacing_m: float = 2.0  # resampling of both profiles
    search_m: float = 40.0  # shifts tried either side of the current estimate (at least)
    max_search_m: float = 500.0
    step_m: float = 0.5
    every_m: float = 200.0  # distance driven between fixes
    global_step_m: float = 2.0  # shift grid of the whole-map search (no position known)
    min_grade_std: float = 0.01  # a flatter stretch gives no fix
    ambiguity_ratio: float = 1.5  # second-best minimum must be this much worse
    map_grade_std: float = 0.008  # the map's grade error (2 m RMSE elevation data)
    map_error_corr_m: float = 150.0  # and its correlation length along the road
    # remove the linear trend of both profiles too (maps from elevation data; off for a
    # map that is the road itself, as in the paper's simulation)
    detrend: bool = True

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not isinstance(value, bool) and not value >= 0.0:
                raise ValueError(f"{name} must be >= 0")
        if not self.spacing_m > 0.0 or self.window_m < 4.0 * self.spacing_m:
            raise ValueError("spacing_m must be > 0 and window_m at least 4 spacings")


@dataclass(frozen=True)
class Fix:
    shift_m: float  # add to the position estimate
    std_m: float
    residual_rad: float  # RMS residual of the match


@dataclass
class GradeProfileMatcher:
    grade_map: GradeMap
    config: MatchConfig = field(default_factory=MatchConfig)
    _s: deque[float] = field(default_factory=deque, init=False)
    _theta: deque[float] = field(default_factory=deque, init=False)
    _last_fix_s: float = field(default=-math.inf, init=False)
    rejected: Counter[str] = field(default_factory=Counter, init=False)

    def add(self, s_odo: float, theta: float) -> None:
        """An inclination sample at odometer distance s_odo (lag already removed)."""
        if self._s and s_odo <= self._s[-1]:
            return  # standing still or going back: nothing new along the road
        self._s.append(s_odo)
        self._theta.append(theta)
        while self._s and self._s[0] < s_odo - self.config.window_m - 10.0:
            self._s.popleft()
            self._theta.popleft()

    def reset(self) -> None:
        self._s.clear()
        self._theta.clear()

    def due(self) -> bool:
        c = self.config
        return (
            bool(self._s)
            and self._s[-1] - self._last_fix_s >= c.every_m
            and (self._s[-1] - self._s[0] >= c.window_m)
        )

    def match(
        self, s_odo_now: float, s_est_now: float, s_std: float = 0.0, eps: float = 0.0
    ) -> Fix | None:
        """Best shift of the estimate, given the odometer and estimated positions now, the
        estimate's std (the search covers at least 4 of them) and the odometer's scale
        error eps (odometer distance = (1 + eps) road distance): over a 400 m window a
        0.5 % scale error would otherwise move the fix by a metre."""
        c = self.config
        grid, measured = self._measured()
        search = min(max(c.search_m, 4.0 * s_std), c.max_search_m)
        shifts = np.arange(-search, search + 1e-9, c.step_m)
        road = s_est_now - (s_odo_now - grid) / (1.0 + eps)
        return self._best_shift(grid, measured, road, shifts, c.step_m, eps)

    def match_global(self, s_odo_now: float, eps: float = 0.0) -> Fix | None:
        """Coarse search over the whole map when no position is known at all (beyond the
        paper): the measured window is slid along every position of the map on a
        ``global_step_m`` grid. The fix's ``shift_m`` is then the position now (the shift
        of an estimate of 0); the same ambiguity, edge and flatness tests apply, so a
        road that repeats itself gives no fix until a distinctive stretch is seen."""
        c = self.config
        grid, measured = self._measured()
        road = -(s_odo_now - grid) / (1.0 + eps)  # the window, ending at 0
        first = self.grade_map.s_min - float(road[0]) + 1e-6  # inside despite rounding
        shifts = np.arange(first, self.grade_map.s_max - 1e-6, c.global_step_m)
        if shifts.size < 3:
            return None
        return self._best_shift(grid, measured, road, shifts, c.global_step_m, eps)

    def _measured(self) -> tuple[Array, Array]:
        """The window's inclination on a uniform odometer grid, its mean removed."""
        c = self.config
        self._last_fix_s = self._s[-1]
        s_buf = np.fromiter(self._s, float)
        th_buf = np.fromiter(self._theta, float)
        grid = np.arange(s_buf[-1] - c.window_m, s_buf[-1] + 1e-9, c.spacing_m)
        measured = np.interp(grid, s_buf, th_buf)
        return grid, self._centre(measured[None, :])[0]

    def _centre(self, rows: Array) -> Array:
        """Each row minus its mean and (``detrend``) its least-squares linear trend."""
        centred = rows - rows.mean(axis=1, keepdims=True)
        if not self.config.detrend:
            return centred
        x = np.arange(rows.shape[1], dtype=float)
        x -= x.mean()
        return centred - np.outer(centred @ x / float(x @ x), x)

    def _best_shift(
        self, grid: Array, measured: Array, road: Array, shifts: Array, step: float, eps: float
    ) -> Fix | None:
        """The least-squares shift of the map profile along ``road`` onto ``measured``."""
        c = self.config
        where = road[None, :] + shifts[:, None]
        if where.min() < self.grade_map.s_min or where.max() > self.grade_map.s_max:
            # the search reaches past the map's end (the first window of a drive that
            # starts at the map's start): no fix. Searching only the shifts on the map was
            # tried: on the bundled drive that first fix, on a poorly mapped stretch, is
            # 8 m off and took the RMSE from 3.0 to 9.9 m
            self.rejected["off_map"] += 1
            return None
        raw = np.arcsin(np.asarray(self.grade_map.grade_at(where)))
        profile = self._centre(raw)
        ssd = ((profile - measured[None, :]) ** 2).sum(axis=1)
        k = int(np.argmin(ssd))
        # flatness of the stretch matched (not of the whole search: a global search over
        # a mostly flat map would call every hill featureless)
        if float(profile[k].std()) < c.min_grade_std:
            self.rejected["featureless"] += 1
            return None
        if k == 0 or k == shifts.size - 1:
            self.rejected["edge"] += 1
            return None  # the minimum is at the edge of the search: not found
        # ambiguity: the best value outside the main valley around k
        lo, hi = k, k
        while lo > 0 and ssd[lo - 1] >= ssd[lo]:
            lo -= 1
        while hi < ssd.size - 1 and ssd[hi + 1] >= ssd[hi]:
            hi += 1
        outside = np.concatenate([ssd[:lo], ssd[hi + 1 :]])
        if outside.size and outside.min() < c.ambiguity_ratio * ssd[k]:
            self.rejected["ambiguous"] += 1
            return None
        # sub-step minimum from the parabola through k-1, k, k+1
        a, b, d = ssd[k - 1], ssd[k], ssd[k + 1]
        denom = a - 2.0 * b + d
        frac = 0.5 * (a - d) / denom if denom > 0 else 0.0
        shift = float(shifts[k] + frac * step)
        fitted = 3 if c.detrend else 2  # shift, mean (and trend)
        resid_var = float(ssd[k]) / max(grid.size - fitted, 1)
        # the residual's sensitivity to the shift: the map's slope, centred as the
        # profiles are (a trend or mean in the slope is removed with them, no information)
        slope = self._centre(np.gradient(raw[k], c.spacing_m / (1.0 + eps))[None, :])[0]
        info = float(slope @ slope)
        if info <= 0.0:
            return None
        var = resid_var / info * _correlation_factor(profile[k] - measured)
        # never below what the map's own error allows: a grade error of std sigma_p,
        # correlated over L, moves a least-squares shift by sigma_p^2 L / (ds sum p'^2)
        map_var = c.map_grade_std**2 * c.map_error_corr_m / (c.spacing_m * info)
        var = max(var, map_var)
        return Fix(shift, math.sqrt(var), math.sqrt(resid_var))


def _correlation_factor(residual: Array) -> float:
    """n / n_eff of a residual sequence: 1 + 2 sum of its autocorrelations up to the
    first lag where they turn negative (the usual truncated estimate)."""
    r = residual - residual.mean()
    power = float(r @ r)
    if power <= 0.0:
        return 1.0
    total = 1.0
    for lag in range(1, r.size // 2):
        rho = float(r[:-lag] @ r[lag:]) / power
        if rho <= 0.0:
            break
        total += 2.0 * rho
    return total
