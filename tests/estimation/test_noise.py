"""The white-noise monitor: the noise of a smooth signal, its floor, a break."""

from __future__ import annotations

import numpy as np
import pytest

from vehicle_stack.estimation.noise import WhiteNoiseMonitor


@pytest.mark.parametrize("std", [0.01, 0.05, 0.3])
def test_white_noise_monitor_recovers_the_noise_of_a_smooth_signal(std: float) -> None:
    rng = np.random.default_rng(1)
    t = np.arange(20000) * 0.02
    x = 10.0 + 3.0 * np.sin(0.2 * t) + rng.normal(0.0, std, t.size)
    mon = WhiteNoiseMonitor(initial_std=1.0, floor_std=1e-4)
    for v in x:
        mon.add(float(v))
    assert mon.std == pytest.approx(std, rel=0.1)


def test_white_noise_monitor_floor_and_break() -> None:
    mon = WhiteNoiseMonitor(initial_std=0.1, floor_std=0.02)
    for v in np.full(500, 3.0):
        mon.add(float(v))
    assert mon.std == 0.02  # a constant signal has no noise: the floor holds
    mon.break_sequence()
    mon.add(100.0)  # a jump across a break is not a second difference
    assert mon.std == 0.02
