"""The tracking MPC (control/mpc.py, real OSQP) against an independent dense solve of the QP
in its docstring (with no bound active), and at its limits; with active bounds against
SLSQP in test_mpc_dense.py."""

from __future__ import annotations

import numpy as np
import pytest

from vehicle_stack.config import MpcConfig
from vehicle_stack.control.mpc import TrackingMpc
from vehicle_stack.model.vehicle import VehicleParams

P = VehicleParams()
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
