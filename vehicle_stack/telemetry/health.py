"""Windows behind the 1 Hz health message: input rates and latency percentiles per period.

The pipeline and the live loop count (frames per message, latency samples); at every
health message these turn the counts since the previous one into rates and percentiles.
Pure: no Zenoh, no files, no clocks of their own (times come in as arguments).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping

import numpy as np

LATENCY_SAMPLES = 4096  # per health period; a longer period keeps the newest


class LatencyWindow:
    """Latency samples (us) since the last ``take``, bounded."""

    def __init__(self, maxlen: int = LATENCY_SAMPLES) -> None:
        self._samples: deque[float] = deque(maxlen=maxlen)
        self.total = 0  # samples ever added

    def add(self, us: float) -> None:
        self._samples.append(us)
        self.total += 1

    def take(self) -> dict[str, float | int | None]:
        """p50, p99 and max of the period's samples (None when there were none); resets."""
        n = len(self._samples)
        if n == 0:
            return {"n": 0, "p50_us": None, "p99_us": None, "max_us": None}
        a = np.fromiter(self._samples, dtype=float, count=n)
        self._samples.clear()
        p50, p99 = np.percentile(a, (50, 99))
        return {"n": n, "p50_us": float(p50), "p99_us": float(p99), "max_us": float(a.max())}


class RateWindow:
    """Per-key counts (cumulative) to rates (1/s) over the time since the previous call."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}
        self._t: float | None = None

    def rates(self, counts: Mapping[str, int], t: float) -> dict[str, float]:
        """Rates since the previous call; {} on the first call (no period yet) and when no
        time has passed (the counts then go into the next period)."""
        last, t_last = self._last, self._t
        if t_last is not None and t <= t_last:
            return {}
        self._last, self._t = dict(counts), t
        if t_last is None:
            return {}
        dt = t - t_last
        return {k: (n - last.get(k, 0)) / dt for k, n in sorted(counts.items())}
