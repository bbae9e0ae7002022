"""The estimator against the reference unit (evaluation only: the reference position never
reaches the estimator).

At each valid reference frame the dead-reckoning position and, once the estimator is map
aided, its estimate are compared with the reference; ``PositionErrors`` keeps the running
RMSE, final and max error and the 2-sigma coverage (the ``ekf`` and ``dead_reckoning``
blocks of the replay JSON).
"""

from __future__ import annotations

import math
from collections import deque

from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.messages import ReferencePosition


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
