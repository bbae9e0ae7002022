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

From a known start (the paper's use case: the GPS lost at a known position) the window
need not fill first: it **grows from the start** (``grow``). From ``min_window_m`` of
odometer distance on, every ``grow_every_m``, the whole stretch since the start is
compared with the map for each candidate odometer scale error eps and start error delta
(s(odo) = s0 + delta + (odo - odo0) / (1 + eps)). Both profiles lose their waves longer
than ``highpass_m`` (where an elevation map's error is) and their offset (the
accelerometer bias); the map's gain is fitted for each candidate. The
candidates' profile likelihood (residual variance inflated for the residuals'
correlation) times the priors of eps and delta gives the posterior of (s now, eps): a
:class:`ScaledFix`. A fix is taken only once it is informative: its eps known at
least ``grow_min_gain`` times better than the prior's std (before that, the posterior is
the prior moved by the map's error, which made the bundled drives' first kilometres
worse); if none has been taken by the time the sliding window is full, the sliding fixes
take over there, as without ``grow``. Otherwise after ``grow_max_m``. By default
(``"auto"``, :func:`resolve_grow`) on only where the start is a GNSS fix (a run's
``--reference``): on for a drive from its route's start, the hilly seeds' mean RMSE rose by
0.1-0.2 m; ``experiment outage`` turns it on.
Pure numpy: arrays in, a fix out.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from vehicle_stack.maps.grade_map import GradeMap

Array = npt.NDArray[np.float64]


GROW_AUTO = "auto"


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
    # from a known start: the window grows from it, fixes of (s, eps) from min_window_m
    # (module docstring: taken only when informative, else the sliding fixes from window_m).
    # "auto": on when the start is a GNSS fix, the GPS lost there (a run's --reference,
    # without --start-s: resolve_grow), off otherwise; experiment outage sets it on
    grow: bool | str = GROW_AUTO
    min_window_m: float = 200.0
    grow_max_m: float = 3000.0  # the growing window's longest (then the sliding fixes)
    grow_every_m: float = 100.0
    stretch_step: float = 0.0005  # eps grid step (the range: 3 prior stds either side)
    start_step_m: float = 0.25  # delta grid step (the range: 3 prior stds either side)
    # the growing window's profiles lose their waves longer than this (and any offset)
    highpass_m: float = 300.0
    # a growing window's fix is taken only once it knows eps this much better than its
    # prior (posterior std / prior std): before, the fix is the prior moved by noise
    grow_min_gain: float = 0.8

    def __post_init__(self) -> None:
        if isinstance(self.grow, str) and self.grow != GROW_AUTO:
            raise ValueError(f'grow must be true, false or "{GROW_AUTO}", not {self.grow!r}')
        for name, value in vars(self).items():
            if not isinstance(value, bool | str) and not value >= 0.0:
                raise ValueError(f"{name} must be >= 0")
        if not self.spacing_m > 0.0 or self.window_m < 4.0 * self.spacing_m:
            raise ValueError("spacing_m must be > 0 and window_m at least 4 spacings")


def resolve_grow(config: MatchConfig, at_fix: bool) -> MatchConfig:
    """``grow = "auto"`` made definite: on when the known start is a GNSS fix (``at_fix``:
    the paper's use case, the GPS lost at that fix, where the first kilometre has nothing but
    the odometer before a sliding window fills), off otherwise (a drive from its route's
    start, whose long sliding-window fixes the growing window's handover costs: hilly seeds
    1-10 fed directly, mean RMSE 3.40 m without it, 3.63 m with it)."""
    if config.grow != GROW_AUTO:
        return config
    return replace(config, grow=at_fix)


@dataclass(frozen=True)
class Fix:
    shift_m: float  # add to the position estimate
    std_m: float
    residual_rad: float  # RMS residual of the match


@dataclass(frozen=True)
class ScaledFix:
    """A growing window's fix: the position now and the odometer scale error, their
    posterior covariance (row-major [s, eps])."""

    s_m: float
    eps: float
    cov: tuple[float, float, float, float]
    residual_rad: float


@dataclass
class GradeProfileMatcher:
    grade_map: GradeMap
    config: MatchConfig = field(default_factory=MatchConfig)
    _s: deque[float] = field(default_factory=deque, init=False)
    _theta: deque[float] = field(default_factory=deque, init=False)
    _settled: deque[bool] = field(default_factory=deque, init=False)  # past a transient
    _last_fix_s: float = field(default=-math.inf, init=False)
    rejected: Counter[str] = field(default_factory=Counter, init=False)
    origin: float | None = field(default=None, init=False)  # odometer at a known start
    anchored: bool = field(default=False, init=False)  # a growing window's fix was taken

    def start_at(self, s_odo: float) -> None:
        """The position at odometer s_odo is known (the start): the window grows from it."""
        if self.config.grow is True:  # "auto" unresolved: off (resolve_grow)
            self.origin = s_odo
            self.anchored = False

    @property
    def growing(self) -> bool:
        """Still in the growing window from a known start (shorter than ``grow_max_m``)."""
        return (
            self.origin is not None
            and bool(self._s)
            and self._s[-1] - self.origin < self.config.grow_max_m
        )

    def add(self, s_odo: float, theta: float, settled: bool = True) -> None:
        """An inclination sample at odometer distance s_odo (lag already removed);
        ``settled`` False: in the meter's start-up transient (the growing window leaves it
        out, the sliding window takes it, as it always has)."""
        if self._s and s_odo <= self._s[-1]:
            return  # standing still or going back: nothing new along the road
        self._s.append(s_odo)
        self._theta.append(theta)
        self._settled.append(settled)
        if self.growing and not self.anchored and self._s[-1] - self._s[0] >= self.config.window_m:
            # no growing fix informative by now: the sliding fixes take over, on the
            # schedule they have without ``grow``
            self.origin = None
            self._last_fix_s = -math.inf
        keep = self.config.grow_max_m if self.growing else self.config.window_m
        while self._s and self._s[0] < s_odo - keep - 10.0:
            self._s.popleft()
            self._theta.popleft()
            self._settled.popleft()

    def reset(self) -> None:
        self._s.clear()
        self._theta.clear()
        self._settled.clear()

    def due(self) -> bool:
        c = self.config
        if self.growing:
            assert self.origin is not None
            return (
                self._s[-1] - self.origin >= c.min_window_m
                and self._s[-1] - self._last_fix_s >= c.grow_every_m
            )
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

    def match_from_start(
        self, s_odo_now: float, s0: float, s0_std: float, eps0: float, eps_std: float
    ) -> ScaledFix | None:
        """The growing window's fix (module docstring) at odometer s_odo_now: the whole
        stretch since the known start s0 (std s0_std), the odometer scale error's prior
        eps0 +- eps_std."""
        c = self.config
        assert self.origin is not None
        settled = np.fromiter(self._settled, bool)
        s_buf = np.fromiter(self._s, float)[settled]
        th_buf = np.fromiter(self._theta, float)[settled]
        self._last_fix_s = float(self._s[-1])
        now = s_odo_now - self.origin
        if s_buf.size < 2:
            return None
        first = max(float(s_buf[0]) - self.origin, 0.0)  # the first samples (settled)
        grid = np.arange(first, float(s_buf[-1]) - self.origin + 1e-9, c.spacing_m)
        if grid.size < 8:
            return None
        measured = np.interp(self.origin + grid, s_buf, th_buf)
        measured = self._highpass(measured[None, :])[0]
        half_e = 3.0 * eps_std
        e = eps0 + np.arange(-half_e, half_e + 1e-12, c.stretch_step)
        half_d = 3.0 * s0_std
        d = np.arange(-half_d, half_d + 1e-9, c.start_step_m) if half_d > 0 else np.zeros(1)
        ee, dd = (x.ravel() for x in np.meshgrid(e, d, indexing="ij"))
        ends = s0 + dd + now / (1.0 + ee)
        if ends.max() > self.grade_map.s_max:
            self.rejected["off_map"] += 1
            return None
        where = s0 + dd[:, None] + grid[None, :] / (1.0 + ee[:, None])
        profile = np.arcsin(np.asarray(self.grade_map.grade_at(where)))
        profile = self._highpass(profile)
        energy = (profile * profile).sum(axis=1)
        cross = profile @ measured
        gain = np.maximum(cross, 0.0) / np.maximum(energy, 1e-300)  # the map's gain, >= 0
        ssr = float(measured @ measured) - gain * cross
        k = int(np.argmin(ssr))
        resid = measured - gain[k] * profile[k]
        resid_var = max(float(ssr[k]) / max(grid.size - 3, 1), 1e-12)
        # featureless: the map's high-passed grade below min_grade_std, or, where the map
        # fits better than that, below twice the fit's own residual (an exact map's 0.5 %
        # of grade is a feature against the sensors' 0.2 %: map build's map of an exact
        # altitude track, outage seeds 1-10 through replay, 0.60x -> 0.52x of velocity
        # integration's RMSE; the elevation maps unchanged)
        floor = min(c.min_grade_std, 2.0 * math.sqrt(resid_var))
        if float(np.sqrt(energy.max() / grid.size)) < floor:
            self.rejected["featureless"] += 1
            return None
        # independent samples in the window: from the residual's own correlation (one per
        # 150 m of road, the map error's correlation, was tried: flatter, 0.82x against
        # 0.73x of velocity integration's RMSE on outage seeds 1-10, coverage 100 %)
        factor = _correlation_factor(resid)
        n_eff = grid.size / factor
        loglik = -0.5 * n_eff * ssr / (grid.size * resid_var)
        loglik -= 0.5 * ((ee - eps0) / max(eps_std, 1e-12)) ** 2
        if s0_std > 0:
            loglik -= 0.5 * (dd / s0_std) ** 2
        w = np.exp(loglik - loglik.max())
        w /= w.sum()
        s_now = s0 + dd + now / (1.0 + ee)
        s_mean, e_mean = float(w @ s_now), float(w @ ee)
        ds, de = s_now - s_mean, ee - e_mean
        # the grids' own resolution as a uniform error of one step
        q_e = c.stretch_step**2 / 12.0
        q_s = c.start_step_m**2 / 12.0 + q_e * now**2
        cov = np.array(
            [
                [float(w @ (ds * ds)) + q_s, float(w @ (ds * de)) - q_e * now],
                [float(w @ (ds * de)) - q_e * now, float(w @ (de * de)) + q_e],
            ]
        )
        # never below what the map's stated accuracy allows (as for a sliding fix): the
        # whole posterior is widened until the position's variance reaches that floor.
        # The floor's map error (variance times correlation length) is the smaller of the
        # stated one (map_grade_std over map_error_corr_m) and the fit's own residual
        # (its variance times its correlation length: map error and sensor noise
        # together): a map that fits to the sensors' noise is not floored at 2 m elevation
        # data's 0.8 % over 150 m. Outage seeds 1-10, the exact road as the map: 0.90x of
        # velocity integration's first-km RMSE with the stated floor (no growing fix
        # taken), 0.27x with this one; the elevation maps 0.71x -> 0.68x
        slope = self._centre(np.gradient(profile[k], c.spacing_m)[None, :])[0]
        info = float(slope @ slope)
        if info > 0.0:
            stated = c.map_grade_std**2 * c.map_error_corr_m
            map_var = min(stated, resid_var * factor * c.spacing_m) / (c.spacing_m * info)
            cov *= max(1.0, map_var / cov[0, 0])
        if cov[1, 1] > (c.grow_min_gain * eps_std) ** 2:
            self.rejected["uninformative"] += 1
            return None
        self.anchored = True
        flat = (float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 0]), float(cov[1, 1]))
        return ScaledFix(s_mean, e_mean, flat, math.sqrt(resid_var))

    def _highpass(self, rows: Array) -> Array:
        """Each row minus its moving average over ``highpass_m`` (the average of the
        samples inside the row near its ends): the long waves, where a map from elevation
        data has its error, and any offset (accelerometer bias) are removed. Without
        ``detrend`` (an exact map, whose long hills are real road) only the mean."""
        if not self.config.detrend:
            return rows - rows.mean(axis=1, keepdims=True)
        width = self.config.highpass_m / self.config.spacing_m
        half = max(round(width / 2.0), 1)
        n = rows.shape[1]
        csum = np.concatenate([np.zeros((rows.shape[0], 1)), np.cumsum(rows, axis=1)], axis=1)
        idx = np.arange(n)
        lo = np.maximum(idx - half, 0)
        hi = np.minimum(idx + half + 1, n)
        return rows - (csum[:, hi] - csum[:, lo]) / (hi - lo)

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
