"""Accelerometer bias: the paper's least-squares calibration recovering a simulated linear
drift within 10 % (the online bias state: test_ekf.py; the command:
tests/commands/test_calibrate_bias.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.estimation_sim import B0, B1, rolling_map, simulate, stream
from vehicle_stack.estimation.bias import fit_linear_bias, measured_inclination, slope_error
from vehicle_stack.estimation.preprocessing import InclinationMeter
from vehicle_stack.model.vehicle import G

REPLAY = Path(__file__).resolve().parents[2] / "replay"


def test_fit_linear_bias_both_forms() -> None:
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 1000.0, 5000)
    e = 0.002 + 1e-6 * t + rng.normal(0.0, 0.001, t.size)
    fit = fit_linear_bias(t, e)
    assert fit.b0_rad == pytest.approx(0.002, abs=3 * fit.b0_std_rad)
    assert fit.b_rad_per_s == pytest.approx(1e-6, abs=3 * fit.b_std_rad_per_s)
    assert fit.accel_calibration == pytest.approx((G * fit.b0_rad, G * fit.b_rad_per_s))
    paper = fit_linear_bias(t, 1e-6 * t + rng.normal(0.0, 0.001, t.size), with_offset=False)
    assert paper.b0_rad == 0.0
    assert paper.b_rad_per_s == pytest.approx(1e-6, rel=0.05)
    e[::7] = np.nan  # non-finite samples are left out, not propagated
    assert math.isfinite(fit_linear_bias(t, e).b_rad_per_s)
    with pytest.raises(ValueError, match="finite samples"):
        fit_linear_bias(t[:2], e[:2])
    with pytest.raises(ValueError, match="finite samples"):
        fit_linear_bias(np.full(10, 3.0), np.zeros(10))


@pytest.mark.parametrize("seed", [1, 2])
def test_paper_calibration_recovers_a_linear_drift(seed: int) -> None:
    gm = rolling_map()
    d = simulate(gm, seed)
    meter = InclinationMeter(0.5, 100.0, 50.0)
    trace = measured_inclination(*stream(d), meter)
    t_e, e = slope_error(trace, d.t[::10], d.s[::10], gm)
    assert t_e.size > 0.9 * trace.t.size
    fit = fit_linear_bias(t_e, e)
    b0, b1 = fit.accel_calibration
    assert b1 == pytest.approx(B1, rel=0.1)
    assert b0 == pytest.approx(B0, rel=0.1)
    # the wrong lag (none) leaves the grade in the error: a far worse fit
    lagless = slope_error(type(trace)(trace.t, trace.theta, trace.v, 0.0), d.t[::10], d.s[::10], gm)
    assert fit_linear_bias(*lagless).residual_rad > 1.5 * fit.residual_rad
