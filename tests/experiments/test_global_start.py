"""The global-start experiment's summary of a trace."""

from __future__ import annotations

import math

import numpy as np
import pytest


def test_global_start_experiment_summary(tmp_path) -> None:
    """The experiment's figures from a trace (s_ref, error, located); the drives
    themselves take minutes (``vehicle-stack experiment global-start``)."""
    from vehicle_stack.cli import main
    from vehicle_stack.experiments.global_start import summarize

    s = np.arange(100.0, 2100.0, 100.0)
    e = np.where(s < 1100.0, 300.0, np.where(s < 1500.0, 8.0, 2.0))
    located = s >= 1100.0
    out = summarize(np.column_stack([s, e, located]))
    assert out["start_s_m"] == 100.0
    assert out["located_after_m"] == 1000.0 and out["error_at_lock_m"] == 8.0
    assert out["below_5m_after_m"] == 1400.0
    assert out["rmse_after_lock_m"] == pytest.approx(math.sqrt((4 * 64 + 6 * 4) / 10))
    assert out["final_error_m"] == 2.0
    never = summarize(np.column_stack([s, e, np.zeros_like(s)]))
    assert never["located_after_m"] is None and never["below_5m_after_m"] is None
    assert never["rmse_after_lock_m"] is None
    assert main(["experiment", "global-start", "--runs", "0", "--out", str(tmp_path)]) == 2
