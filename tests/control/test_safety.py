"""The safety gate (control/safety.py): clamping, rate limit, the stale-input and
solver-failure fallbacks, its output always within limits."""

from __future__ import annotations

import numpy as np
import pytest

from vehicle_stack.control.safety import SafetyConfig, SafetyGate
from vehicle_stack.messages import CommandMode
from vehicle_stack.model.vehicle import VehicleParams

P = VehicleParams()
TS = 0.2
FRESH = 0.0  # input age of a fresh wheel speed
STALE = 1.0  # > stale_periods * Ts = 0.4 s


def gate(**cfg: float) -> SafetyGate:
    return SafetyGate(P, SafetyConfig(**cfg), TS)


def test_request_above_u_max_is_clamped_and_counted() -> None:
    g = gate(rate_limit_n_per_s=1e9)
    assert g.apply(0.0, TS, 5000.0, FRESH) == (3000.0, CommandMode.TRACKING)
    assert g.clamped == 1
    assert g.apply(0.2, TS, -9000.0, FRESH) == (-3000.0, CommandMode.TRACKING)
    assert g.clamped == 2
    assert g.apply(0.4, TS, 1234.0, FRESH) == (1234.0, CommandMode.TRACKING)
    assert g.clamped == 2
    assert g.rate_limited == 0


def test_rate_limit_per_period() -> None:
    g = gate()  # 5000 N/s: 1000 N per 0.2 s
    out = [g.apply(0.2 * k, TS, 3000.0, FRESH)[0] for k in range(5)]
    assert out == pytest.approx([1000.0, 2000.0, 3000.0, 3000.0, 3000.0])
    assert g.rate_limited == 2
    down = [g.apply(1.0 + 0.2 * k, TS, -2500.0, FRESH)[0] for k in range(7)]
    assert down == pytest.approx([2000.0, 1000.0, 0.0, -1000.0, -2000.0, -2500.0, -2500.0])
    # a request beyond the limits is clamped first, then rate limited from there
    g2 = gate()
    assert g2.apply(0.0, TS, 7000.0, FRESH) == (pytest.approx(1000.0), CommandMode.TRACKING)
    assert (g2.clamped, g2.rate_limited) == (1, 1)
    # the step follows the dt given
    g3 = gate()
    assert g3.apply(0.0, 0.05, 3000.0, FRESH)[0] == pytest.approx(250.0)


def test_stale_input_cuts_traction_at_once_then_brakes_gently() -> None:
    g = gate()
    for k in range(3):
        g.apply(0.2 * k, TS, 3000.0, FRESH)
    assert g.u_prev == pytest.approx(3000.0)
    # age exactly stale_periods * Ts is still fresh
    assert g.apply(0.6, TS, 3000.0, 0.4)[1] == CommandMode.TRACKING
    # stale: traction cut to 0 at once (no ramp), whatever the controller asks
    t0 = 1.0
    assert g.apply(t0, TS, 3000.0, STALE) == (0.0, CommandMode.SAFE_COAST)
    for k in range(1, 5):  # coasting for coast_s = 1 s
        assert g.apply(t0 + 0.2 * k, TS, 3000.0, STALE) == (0.0, CommandMode.SAFE_COAST)
    # then SAFE_BRAKE, reached at the rate limit (250 N per 0.05 s) and held
    brake = [g.apply(t0 + 1.0 + 0.05 * k, 0.05, 3000.0, STALE) for k in range(6)]
    assert [m for _, m in brake] == [CommandMode.SAFE_BRAKE] * 6
    assert [u for u, _ in brake] == pytest.approx([-250.0, -500.0, -750.0, -800.0, -800.0, -800.0])
    # fresh input again: tracking, ramping up from the brake
    u, mode = g.apply(t0 + 1.5, TS, 3000.0, FRESH)
    assert mode == CommandMode.TRACKING
    assert u == pytest.approx(-800.0 + 1000.0)
    assert g.stale_since is None


def test_stale_keeps_braking_already_applied() -> None:
    g = gate()
    for k in range(4):
        g.apply(0.2 * k, TS, -3000.0, FRESH)
    assert g.u_prev == pytest.approx(-3000.0)
    assert g.apply(1.0, TS, 500.0, STALE) == (pytest.approx(-3000.0), CommandMode.SAFE_COAST)
    assert g.apply(2.0, TS, 500.0, STALE) == (pytest.approx(-3000.0), CommandMode.SAFE_BRAKE)
    assert g.apply(2.2, TS, 500.0, STALE) == (pytest.approx(-3000.0), CommandMode.SAFE_BRAKE)


def test_stale_timer_restarts_after_fresh_input() -> None:
    g = gate()
    assert g.apply(0.0, TS, 0.0, STALE)[1] == CommandMode.SAFE_COAST
    assert g.apply(0.8, TS, 0.0, STALE)[1] == CommandMode.SAFE_COAST
    assert g.apply(1.0, TS, 0.0, FRESH)[1] == CommandMode.TRACKING
    assert g.apply(1.2, TS, 0.0, STALE)[1] == CommandMode.SAFE_COAST  # a new 1 s of coasting
    assert g.apply(2.0, TS, 0.0, STALE)[1] == CommandMode.SAFE_COAST
    assert g.apply(2.2, TS, 0.0, STALE)[1] == CommandMode.SAFE_BRAKE


def test_solver_failure_falls_back_without_traction() -> None:
    g = gate()
    g.apply(0.0, TS, 800.0, FRESH)
    assert g.apply(0.2, TS, None, FRESH) == (0.0, CommandMode.FALLBACK)
    g.apply(0.4, TS, -1500.0, FRESH)
    assert g.apply(0.6, TS, None, FRESH) == (pytest.approx(-1000.0), CommandMode.FALLBACK)
    assert g.apply(0.8, TS, None, FRESH) == (pytest.approx(-1000.0), CommandMode.FALLBACK)
    # stale beats a solver failure
    assert g.apply(1.0, TS, None, STALE)[1] == CommandMode.SAFE_COAST
    # a good solution again: tracking
    assert g.apply(1.2, TS, 0.0, FRESH) == (pytest.approx(0.0), CommandMode.TRACKING)


def test_gate_output_always_within_limits() -> None:
    rng = np.random.default_rng(17)
    g = gate()
    for k in range(2000):
        req = None if rng.random() < 0.1 else float(rng.normal(0.0, 6000.0))
        age = float(rng.choice([0.0, 0.3, 0.5, 2.0]))
        u_prev = g.u_prev
        u, mode = g.apply(0.2 * k, TS, req, age)
        assert P.u_min_n <= u <= P.u_max_n
        if mode == CommandMode.TRACKING:
            assert abs(u - u_prev) <= 1000.0 + 1e-9
        else:
            assert u <= max(u_prev, 0.0) + 1e-9 and u <= 0.0
