"""The 2-state covariance algebra in floats against the same formulas in numpy."""

from __future__ import annotations

import numpy as np

from vehicle_stack.estimation import kalman2


def _random_case(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    A = rng.normal(size=(2, 2))
    P = A @ A.T + 0.1 * np.eye(2)
    F = np.eye(2) + rng.normal(scale=0.1, size=(2, 2))
    B = rng.normal(size=(2, 2))
    Q = B @ B.T
    H = rng.normal(size=2)
    return P, F, Q, H


def test_propagate_is_f_p_ft_plus_q() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        P, F, Q, _ = _random_case(rng)
        got = np.array(kalman2.propagate(P.ravel().tolist(), F.ravel(), Q.ravel())).reshape(2, 2)
        np.testing.assert_allclose(got, F @ P @ F.T + Q, rtol=1e-13, atol=1e-15)


def test_update_is_the_joseph_form() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        P, _, _, H = _random_case(rng)
        r = float(rng.uniform(0.01, 1.0))
        PHt, s_var = kalman2.innovation_variance(P.ravel().tolist(), H.tolist(), r)
        np.testing.assert_allclose(PHt, P @ H, rtol=1e-13, atol=1e-15)
        assert abs(s_var - (H @ P @ H + r)) <= 1e-13 * abs(s_var)
        K = np.array(PHt) / s_var
        IKH = np.eye(2) - np.outer(K, H)
        want = IKH @ P @ IKH.T + r * np.outer(K, K)
        got = kalman2.joseph_update(P.ravel().tolist(), K.tolist(), H.tolist(), r)
        np.testing.assert_allclose(np.array(got).reshape(2, 2), want, rtol=1e-12, atol=1e-14)
