"""Sensor noise levels learned from the signals themselves.

A filter whose R is ten times too small gates every measurement out; one whose R is ten
times too large ignores them. Rather than tune the noise to one car or one log, the white
noise of each signal is estimated online from its second differences: for a smooth true
signal x plus white noise of std sigma, the second difference x[k] - 2 x[k-1] + x[k-2] is
dominated by the noise and has variance 6 sigma^2. An exponentially weighted mean over a
window of ``window`` samples tracks slow changes; only samples while moving count for the
wheel speeds (at standstill they read exactly zero). The result never falls below a floor
(the configured one, about the DBC quantization) nor below the quantization noise q / sqrt(12)
of the signal's own resolution q, measured as the smallest step between two samples that
differ: a 1 km/h OBD speed held at 2 Hz has second differences of 0 most of the time,
yet its noise is 0.08 m/s, not the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class WhiteNoiseMonitor:
    initial_std: float
    floor_std: float
    window: int = 2000
    _x1: float | None = field(default=None, init=False)
    _x2: float | None = field(default=None, init=False)
    _var6: float = field(init=False)
    samples: int = field(default=0, init=False)
    quantum: float = field(default=0.0, init=False)  # smallest step seen (0: none yet)

    def __post_init__(self) -> None:
        self._var6 = 6.0 * self.initial_std**2

    def add(self, x: float) -> None:
        if self._x1 is not None and x != self._x1:
            step = abs(x - self._x1)
            self.quantum = step if self.quantum == 0.0 else min(self.quantum, step)
        if self._x1 is not None and self._x2 is not None:
            d2 = x - 2.0 * self._x1 + self._x2
            # robust to single outliers: clip at 5 sigma of the current estimate
            d2sq = min(d2 * d2, 25.0 * self._var6)
            n = min(self.samples + 1, self.window)
            self._var6 += (d2sq - self._var6) / n
            self.samples += 1
        self._x2, self._x1 = self._x1, x

    def break_sequence(self) -> None:
        """The next sample does not follow the last one (gap, standstill)."""
        self._x1 = self._x2 = None

    @property
    def std(self) -> float:
        return max(math.sqrt(self._var6 / 6.0), self.floor_std, self.quantum / math.sqrt(12.0))
