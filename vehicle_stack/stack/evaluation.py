"""The estimator against a position reference (evaluation only: the reference position
never reaches the estimator).

At each valid reference fix the dead-reckoning position and, once the estimator is map
aided, its estimate are compared with the reference; ``PositionErrors`` keeps the running
RMSE, final and max error and the 2-sigma coverage (the ``ekf`` and ``dead_reckoning``
blocks of the replay JSON).

Without ``--reference`` the reference is the profile's reference unit on the bus, taken as
it comes (the simulated drives). With it (``Reference``, docs/reference.md) it is a file
(GPX, CSV) or the bus (a reference unit's s, or GNSS latitude/longitude projected onto the
map's s), its times shifted by ``--reference-offset``, its fixes gated (valid flag,
accuracy, distance off the map) and counted; and, unless ``--start-s`` is given, the
estimator starts at its first valid fix (the moment GPS is lost).
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import Any

from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.io.reference_files import ReferenceConfig, ReferenceTrack
from vehicle_stack.maps.projection import MapProjection
from vehicle_stack.messages import GnssFix, ReferencePosition
from vehicle_stack.stack.clock import FrameClock

#: ``--reference bus``: the reference is on the bus (the profile's ``[reference]``).
BUS = "bus"


class PositionErrors:
    """Errors of an estimator against the reference unit, sampled at its frames: RMSE,
    final and max error kept as running sums (in sample order), the samples themselves
    in ``errors`` (the last ``history`` of them; all when None)."""

    def __init__(self, history: int | None = None) -> None:
        self.errors: deque[float] | list[float] = deque(maxlen=history) if history else []
        self.within_2sigma = 0
        self.with_sigma = 0
        self._n = 0
        self._sum_sq = 0.0
        self._max_abs = 0.0

    def add(self, e: float, var: float = math.nan) -> None:
        self.errors.append(e)
        self._n += 1
        self._sum_sq += e * e
        self._max_abs = max(self._max_abs, abs(e))
        if math.isfinite(var):
            self.with_sigma += 1
            self.within_2sigma += abs(e) <= 2.0 * math.sqrt(max(var, 0.0))

    def summary(self) -> dict[str, float]:
        if not self._n:
            return {}
        out = {
            "rmse_m": math.sqrt(self._sum_sq / self._n),
            "final_error_m": abs(self.errors[-1]),
            "max_error_m": self._max_abs,
            "n": self._n,
        }
        if self.with_sigma:
            out["within_2sigma"] = self.within_2sigma / self.with_sigma
        return out


def add_reference(
    est: Estimator, m: ReferencePosition, dr_errors: PositionErrors, ekf_errors: PositionErrors
) -> None:
    """One reference frame: the dead-reckoning error (once it has a speed) and the
    estimate's error with its variance (once map aided)."""
    if not m.valid or est.dead_reckoning.t is None:
        return
    dr_errors.add(est.dead_reckoning.position_at(m.t) - m.s_m)
    if est.map_aided:
        e = est.estimate(m.t)
        ekf_errors.add(e.s_m - m.s_m, e.p_ss)


@dataclass(frozen=True)
class ReferenceOptions:
    """``--reference TRACK|bus``, ``--reference-offset S``, ``--start-s S``."""

    source: str  # BUS or a file
    offset_s: float = 0.0  # added to the reference's times
    start_s: float | None = None  # the estimator's start s (None: the first valid fix)


class Reference:
    """A run's position reference: its fixes in time order, gated and on the map's s.

    The fixes come from a file (``track``, times on the log's clock: converted with the
    pipeline's ``FrameClock``) or from the bus (``push``, times on the pipeline's clock);
    ``due`` hands out the kept ones whose time the clock has reached, as
    ``ReferencePosition`` on the map's s. Dropped fixes are counted by reason:
    ``invalid`` (flagged invalid, or no position), ``accuracy`` (the bus's accuracy worse
    than ``max_accuracy_m``), ``off_map`` (farther than ``max_cross_track_m`` off the map's
    polyline, or past its ends), ``outside_log`` (a file's fixes before the first frame or
    after the last)."""

    def __init__(
        self,
        options: ReferenceOptions,
        config: ReferenceConfig,
        track: ReferenceTrack | None = None,
        projection: MapProjection | None = None,
    ) -> None:
        self.options = options
        self.config = config
        self.track = track
        self.projection = projection
        self.fixes = 0  # fixes seen (a file's: all of them)
        self.kept = 0
        self.dropped: Counter[str] = Counter()
        self.start: tuple[float, float] | None = None  # (t, s) of the estimator's start
        self._queue: deque[ReferencePosition | GnssFix] = deque()  # the bus's, not yet due
        self._next = 0  # the file's next fix
        self._last: tuple[float, float] | None = None  # (t, s) of the last kept fix
        self._cross_sq = 0.0
        self._cross_max = 0.0
        if track is not None:
            self.fixes = len(track.t_s)

    # -- the start (the one place of the start rule) -------------------------------------
    def configure(self, config: Config) -> Config:
        """The config the run starts with: with ``--start-s`` the estimator starts there
        (at the first frame); without it at the first valid fix (``starts_at``)."""
        if self.options.start_s is None:
            return config
        estimator = dataclasses.replace(config.estimator, s0_m=self.options.start_s)
        return dataclasses.replace(config, estimator=estimator)

    def starts_at(self, m: ReferencePosition) -> bool:
        """Whether the estimator (re)starts at this kept fix, at its s: the first one,
        unless ``--start-s`` is given. Frames before it do not drive the estimator."""
        if self.options.start_s is not None or self.start is not None:
            return False
        self.start = (m.t, m.s_m)
        return True

    # -- fixes ---------------------------------------------------------------------------
    def push(self, m: ReferencePosition | GnssFix) -> None:
        """A reference message from the bus (ignored when the reference is a file)."""
        if self.track is not None:
            return
        self.fixes += 1
        self._queue.append(dataclasses.replace(m, t=m.t + self.options.offset_s))

    def due(self, clock: FrameClock) -> list[ReferencePosition]:
        """The kept fixes up to the clock's time, in time order (each handed out once)."""
        out: list[ReferencePosition] = []
        now = clock.now
        if self.track is not None and clock.t0_us is not None:
            t_s, offset = self.track.t_s, self.options.offset_s
            while self._next < len(t_s):
                t = (round((float(t_s[self._next]) + offset) * 1e6) - clock.t0_us) * 1e-6
                if t > now:
                    break
                i, self._next = self._next, self._next + 1
                if t < 0.0:
                    self.dropped["outside_log"] += 1
                    continue
                self._keep(self._file_fix(i, t), out)
        while self._queue and self._queue[0].t <= now:
            self._keep(self._queue.popleft(), out)
        return out

    def _file_fix(self, i: int, t: float) -> ReferencePosition | GnssFix:
        track = self.track
        assert track is not None
        if track.lat_deg is not None and track.lon_deg is not None:
            return GnssFix(t, float(track.lat_deg[i]), float(track.lon_deg[i]))
        assert track.s_m is not None
        return ReferencePosition(t, float(track.s_m[i]), math.nan)

    def _keep(self, fix: ReferencePosition | GnssFix, out: list[ReferencePosition]) -> None:
        m = self._on_map(fix)
        if m is not None:
            self.kept += 1
            self._last = (m.t, m.s_m)
            out.append(m)

    def _on_map(self, fix: ReferencePosition | GnssFix) -> ReferencePosition | None:
        """The fix on the map's s, or None (dropped, counted)."""
        if isinstance(fix, ReferencePosition):
            if not fix.valid or not math.isfinite(fix.s_m):
                self.dropped["invalid"] += 1
                return None
            return fix
        if not fix.valid or not (math.isfinite(fix.lat_deg) and math.isfinite(fix.lon_deg)):
            self.dropped["invalid"] += 1
            return None
        if fix.accuracy_m > self.config.max_accuracy_m:  # NaN (not given) passes
            self.dropped["accuracy"] += 1
            return None
        assert self.projection is not None  # build.py: a lat/lon reference needs one
        last = self._last
        near, dt_s = (None, math.inf) if last is None else (last[1], fix.t - last[0])
        p = self.projection.project(
            fix.lat_deg, fix.lon_deg, near, dt_s, self.config.max_cross_track_m
        )
        if not p.on_map(self.config.max_cross_track_m):
            self.dropped["off_map"] += 1
            return None
        self._cross_sq += p.cross_track_m**2
        self._cross_max = max(self._cross_max, p.cross_track_m)
        return ReferencePosition(fix.t, p.s_m, math.nan)

    # -- the end -------------------------------------------------------------------------
    def check_overlap(self, clock: FrameClock) -> None:
        """A file none of whose fixes falls within the log: InputError (exit 2)."""
        track = self.track
        if track is None or self.fixes == 0:
            return
        outside = self.dropped["outside_log"] + (self.fixes - self._next)
        if outside < self.fixes:
            return
        offset = self.options.offset_s
        log = (
            "no frame"
            if clock.t0_us is None
            else (f"{clock.log_time(0.0):.3f} to {clock.log_time(max(clock.now, 0.0)):.3f} s")
        )
        raise InputError(
            f"{track.source}: no overlap with the log (reference {track.t_s[0] + offset:.3f} "
            f"to {track.t_s[-1] + offset:.3f} s with offset {offset:g} s, log {log}; the "
            "times must be on the log's clock: --reference-offset shifts them)"
        )

    def summary(self) -> dict[str, Any]:
        """The ``reference`` block of the JSON."""
        dropped = Counter(self.dropped)
        pending = len(self._queue) + (self.fixes - self._next if self.track is not None else 0)
        if pending:
            dropped["outside_log"] += pending
        if self.track is not None and self.track.untimed:
            dropped["untimed"] += self.track.untimed
        out: dict[str, Any] = {
            "source": self.options.source,
            "offset_s": self.options.offset_s,
            "fixes": self.fixes + (self.track.untimed if self.track is not None else 0),
            "used": self.kept,
            "dropped": dict(sorted(dropped.items())),
            "start": "start_s" if self.options.start_s is not None else "first_fix",
            "start_s": self.options.start_s if self.start is None else self.start[1],
            "start_t_s": 0.0
            if self.options.start_s is not None
            else (None if self.start is None else self.start[0]),
        }
        if self.projection is not None and self.kept:
            out["cross_track_m"] = {
                "rms": math.sqrt(self._cross_sq / self.kept),
                "max": self._cross_max,
            }
        return out
