"""Preprocessing: the streaming low-pass against scipy (and its group delay), the
inclination meter on a constant slope."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from vehicle_stack.estimation.preprocessing import InclinationMeter, StreamingLowPass


def test_streaming_low_pass_matches_scipy_and_its_group_delay() -> None:
    f = StreamingLowPass(0.5, 50.0)
    x = np.random.default_rng(2).normal(size=2000)
    ours = np.array([f(float(v)) for v in x])
    zi = signal.sosfilt_zi(f._sos) * x[0]
    ref, _ = signal.sosfilt(f._sos, x, zi=zi)
    assert np.max(np.abs(ours - ref)) < 1e-12
    # a slow ramp comes out delayed by the group delay
    g = StreamingLowPass(0.5, 50.0)
    ramp = np.arange(5000) * 0.02
    out = np.array([g(float(v)) for v in ramp])
    assert ramp[-1] - out[-1] == pytest.approx(g.group_delay_s, rel=0.01)


def test_inclination_meter_measures_a_constant_slope() -> None:
    meter = InclinationMeter(0.5, 100.0, 50.0)
    grade, accel = 0.05, 0.3  # accelerating uphill
    for k in range(3000):
        t = k * 0.01
        meter.accel(accel + 9.81 * grade)
        if k % 2 == 0:
            meter.speed(t, 2.0 + accel * t)
    assert meter.theta == pytest.approx(math.asin(grade), abs=1e-4)
