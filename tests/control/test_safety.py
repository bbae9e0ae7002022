"""The safety gate (control/safety.py) and the tracking MPC (control/mpc.py, real OSQP)
against an independent dense solve of the QP in its docstring."""

from __future__ import annotations

import numpy as np
import pytest

from vehicle_stack.config import MpcConfig, SafetyConfig
from vehicle_stack.control.mpc import TrackingMpc
from vehicle_stack.control.safety import SafetyGate
from vehicle_stack.messages import CommandMode
from vehicle_stack.model.vehicle import VehicleParams

P = VehicleParams()
TS = 0.2
FRESH = 0.0  # input age of a fresh wheel speed
STALE = 1.0  # > stale_periods * Ts = 0.4 s


def gate(**cfg: float) -> SafetyGate:
    return SafetyGate(P, SafetyConfig(**cfg), TS)


# ------------------------------------------------------------------------------ safety gate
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


# ------------------------------------------------------------------------------ MPC
MPC = MpcConfig()


def make_mpc() -> TrackingMpc:
    return TrackingMpc(P, MPC.horizon, MPC.ts_s, MPC.gamma, MPC.terminal_weight, MPC.slack_weight)


def dense_first_input_n(
    v0: float, v_ref: np.ndarray, grade: np.ndarray, v_lin: np.ndarray
) -> tuple[float, np.ndarray]:
    """The docstring's QP without active bounds, built and solved independently.

    min sum_{k=1..N-1} (v_k - vref_k)^2 + W (v_N - vref_N)^2 + gamma sum u_k^2  (u in kN)
    s.t. v_{k+1} = v_k + Ts/m (u_k - F_air(v_k) - F_roll(p_k) - F_grav(p_k)),
    F_air linearized about v_lin_k: k v^2 ~ k v_lin^2 + 2 k v_lin (v - v_lin).
    With the bounds inactive the slacks are zero and the prediction is affine in u:
    v = A u + b, so the optimum is a linear least-squares problem.
    """
    n = v_ref.size
    m, ts, kd = P.mass_kg, MPC.ts_s, P.drag_factor
    w = np.ones(n)
    w[-1] = MPC.terminal_weight
    # v_{k+1} = a_k v_k + beta u_k + c_k
    a = 1.0 - ts * 2.0 * kd * v_lin / m
    beta = ts * 1000.0 / m  # per kN
    resist = m * P.g * (P.rolling_coefficient * np.sqrt(1.0 - grade**2) + grade)
    c = ts / m * (kd * v_lin**2 - resist)
    A = np.zeros((n, n))
    b = np.zeros(n)
    for k in range(n):
        if k > 0:
            A[k] = a[k] * A[k - 1]
        A[k, k] = beta
        b[k] = a[k] * (b[k - 1] if k > 0 else v0) + c[k]
    sw = np.sqrt(w)
    lhs = np.vstack([sw[:, None] * A, np.sqrt(MPC.gamma) * np.eye(n)])
    rhs = np.concatenate([sw * (v_ref - b), np.zeros(n)])
    u_kn, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return float(u_kn[0] * 1000.0), A @ u_kn + b


def _case(rng: np.random.Generator) -> tuple[float, np.ndarray, np.ndarray]:
    v0 = float(rng.uniform(5.0, 20.0))
    v_ref = v0 + rng.uniform(-0.3, 0.3) + np.cumsum(rng.uniform(-0.05, 0.05, MPC.horizon))
    grade = rng.uniform(-0.04, 0.04, MPC.horizon)
    return v0, v_ref, grade


def test_mpc_first_input_matches_a_dense_solve() -> None:
    rng = np.random.default_rng(2)
    wide = np.full(MPC.horizon, 1e3)
    for _ in range(8):
        v0, v_ref, grade = _case(rng)
        mpc = make_mpc()
        res = mpc.solve(v0, v_ref, grade, -wide, wide)
        assert res.solved, res.status
        u_dense, v_dense = dense_first_input_n(v0, v_ref, grade, np.full(MPC.horizon, v0))
        assert abs(u_dense) < 2500.0  # the case has inactive bounds
        assert res.u_n == pytest.approx(u_dense, abs=1.0)  # 1 N = 1e-3 kN
        np.testing.assert_allclose(res.v_pred, v_dense, atol=2e-3)


def test_mpc_relinearizes_about_the_shifted_prediction() -> None:
    rng = np.random.default_rng(4)
    wide = np.full(MPC.horizon, 1e3)
    mpc = make_mpc()
    v0, v_ref, grade = _case(rng)
    first = mpc.solve(v0, v_ref, grade, -wide, wide)
    assert first.solved
    v1 = float(first.v_pred[0])
    v_ref2 = v_ref + 0.1
    second = mpc.solve(v1, v_ref2, grade, -wide, wide)
    assert second.solved
    v_lin = np.concatenate([[v1], first.v_pred[1:]])
    u_dense, _ = dense_first_input_n(v1, v_ref2, grade, v_lin)
    assert second.u_n == pytest.approx(u_dense, abs=1.0)


@pytest.mark.parametrize(
    ("v0", "v_ref", "u_expected"), [(10.0, 40.0, 3000.0), (20.0, 0.0, -3000.0)]
)
def test_mpc_saturates_at_the_input_limits(v0: float, v_ref: float, u_expected: float) -> None:
    n = MPC.horizon
    res = make_mpc().solve(v0, np.full(n, v_ref), np.zeros(n), np.zeros(n), np.full(n, 60.0))
    assert res.solved, res.status
    assert res.u_n == pytest.approx(u_expected, abs=1.0)


def test_mpc_outputs_always_within_limits() -> None:
    rng = np.random.default_rng(23)
    n = MPC.horizon
    mpc = make_mpc()
    for _ in range(300):
        v0 = float(rng.uniform(0.0, 35.0))
        v_ref = rng.uniform(0.0, 35.0, n)
        v_max = np.maximum(v_ref, rng.uniform(0.0, 35.0, n))
        v_min = np.minimum(v_ref, 0.5 * v_max)
        grade = rng.uniform(-0.08, 0.08, n)
        res = mpc.solve(v0, v_ref, grade, v_min, v_max)
        assert P.u_min_n <= res.u_n <= P.u_max_n
        if res.solved:
            assert np.all(np.isfinite(res.v_pred))
        else:
            assert res.u_n == 0.0


def test_mpc_holds_speed_with_the_resistive_force() -> None:
    """Tracking a constant reference at the current speed: u is about the resistance."""
    n = MPC.horizon
    v0, grade = 15.0, 0.02
    # a light effort weight (the default 1.0 lets the speed sag more over the horizon)
    mpc = TrackingMpc(P, n, MPC.ts_s, 0.05, MPC.terminal_weight, MPC.slack_weight)
    res = mpc.solve(v0, np.full(n, v0), np.full(n, grade), np.full(n, 7.5), np.full(n, 15.0))
    assert res.solved
    hold = P.drag_factor * v0**2 + P.mass_kg * P.g * (
        P.rolling_coefficient * np.sqrt(1 - grade**2) + grade
    )
    # the effort weight pulls u a little below the holding force
    assert 0.8 * hold < res.u_n <= hold + 1.0


def test_mpc_rejects_a_zero_horizon() -> None:
    with pytest.raises(ValueError, match="horizon"):
        TrackingMpc(P, 0, 0.2, 0.05, 10.0, 100.0)
