"""TrackingMpc (OSQP, sparse, updated and warm started) against a dense solve of the same
QP built here from the docstring of control/mpc.py alone, with scipy's SLSQP:

min  sum_{k=1..N-1} (v_k - v_ref,k)^2 + W (v_N - v_ref,N)^2 + gamma sum u_k^2 + rho sum e_k^2
s.t. v_{k+1} = v_k + Ts/m (u_k - F_air(v_k) - F_roll(p_k) - F_grav(p_k)), F_air linearized
     about v_lin,k;  u_min <= u_k <= u_max;  v_min,k - e_k <= v_k <= v_max,k + e_k;  e_k >= 0

u in kN. Random cases, many with active input and speed bounds.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest
from scipy.optimize import Bounds, LinearConstraint, minimize

from vehicle_stack.config import MpcConfig
from vehicle_stack.control.mpc import TrackingMpc
from vehicle_stack.model.vehicle import VehicleParams

Array = npt.NDArray[np.float64]
P = VehicleParams()
CFG = MpcConfig()
N = CFG.horizon
TS = CFG.ts_s


def make_mpc(gamma: float = CFG.gamma) -> TrackingMpc:
    return TrackingMpc(P, N, TS, gamma, CFG.terminal_weight, CFG.slack_weight, 0.0)


def dense_qp(
    v0: float,
    v_ref: Array,
    grade: Array,
    v_min: Array,
    v_max: Array,
    v_lin: Array,
    gamma: float = CFG.gamma,
) -> tuple[Array, Array]:
    """(u in kN, v_1..v_N) of the dense QP, z = [u, v, e], by SLSQP."""
    m, cd, g = P.mass_kg, P.drag_factor, P.g
    resist = m * g * (P.rolling_coefficient * np.sqrt(1.0 - grade**2) + grade)
    w = np.ones(N)
    w[-1] = CFG.terminal_weight
    rho = CFG.slack_weight

    def split(z: Array) -> tuple[Array, Array, Array]:
        return z[:N], z[N : 2 * N], z[2 * N :]

    def cost(z: Array) -> float:
        u, v, e = split(z)
        return float(np.sum(w * (v - v_ref) ** 2) + gamma * np.sum(u**2) + rho * np.sum(e**2))

    def grad(z: Array) -> Array:
        u, v, e = split(z)
        return np.concatenate([2 * gamma * u, 2 * w * (v - v_ref), 2 * rho * e])

    def dyn(z: Array) -> Array:
        u, v, _ = split(z)
        prev = np.concatenate([[v0], v[:-1]])
        drag = cd * v_lin**2 + 2.0 * cd * v_lin * (prev - v_lin)  # first-order Taylor
        return v - prev - TS / m * (1000.0 * u - drag - resist)

    # dyn is affine: its Jacobian is constant
    jac = np.zeros((N, 3 * N))
    for k in range(N):
        jac[k, N + k] = 1.0
        jac[k, k] = -TS / m * 1000.0
        if k > 0:
            jac[k, N + k - 1] = -(1.0 - TS / m * 2.0 * cd * v_lin[k])

    def ineq(z: Array) -> Array:  # >= 0
        _, v, e = split(z)
        return np.concatenate([v_max + e - v, v - v_min + e])

    ijac = np.zeros((2 * N, 3 * N))
    for k in range(N):
        ijac[k, N + k], ijac[k, 2 * N + k] = -1.0, 1.0
        ijac[N + k, N + k], ijac[N + k, 2 * N + k] = 1.0, 1.0

    bounds = [(P.u_min_n / 1000.0, P.u_max_n / 1000.0)] * N + [(None, None)] * N + [(0.0, None)] * N
    z = np.concatenate([np.zeros(N), np.full(N, v0), np.zeros(N)])
    for _ in range(5):  # SLSQP can stop on a line search near the optimum: restart there
        res = minimize(
            cost,
            z,
            jac=grad,
            bounds=bounds,
            constraints=[
                {"type": "eq", "fun": dyn, "jac": lambda z: jac},
                {"type": "ineq", "fun": ineq, "jac": lambda z: ijac},
            ],
            method="SLSQP",
            options={"ftol": 1e-12, "maxiter": 1000},
        )
        z = res.x
        if res.success:
            break
    if not res.success:  # then the interior-point method, with the same linear constraints
        lin = [
            LinearConstraint(jac, dyn(np.zeros(3 * N)) * -1.0, dyn(np.zeros(3 * N)) * -1.0),
            LinearConstraint(ijac, -ineq(np.zeros(3 * N)), np.inf),
        ]
        hess = np.diag(np.concatenate([np.full(N, 2 * gamma), 2 * w, np.full(N, 2 * rho)]))
        res = minimize(
            cost,
            z,
            jac=grad,
            hess=lambda z: hess,
            bounds=Bounds(
                [b[0] if b[0] is not None else -np.inf for b in bounds],
                [b[1] if b[1] is not None else np.inf for b in bounds],
            ),
            constraints=lin,
            method="trust-constr",
            options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000},
        )
        assert res.status in (1, 2), res.message
    u, v, _ = split(res.x)
    return u, v


def _case(rng: np.random.Generator, kind: str) -> tuple[float, Array, Array, Array, Array]:
    v0 = float(rng.uniform(0.5, 20.0))
    grade = rng.uniform(-0.06, 0.06, size=N)
    if kind == "free":
        v_ref = v0 + rng.uniform(-0.3, 0.3, size=N)
        return v0, v_ref, grade, np.full(N, -1e3), np.full(N, 1e3)
    if kind == "u_bound":  # a far reference: the input saturates
        v_ref = np.full(N, v0 + rng.choice([-1.0, 1.0]) * rng.uniform(3.0, 8.0))
        return v0, v_ref, grade, np.full(N, -1e3), np.full(N, 1e3)
    # speed bounds active: the reference lies outside them, the slack takes the rest
    v_ref = v0 + rng.uniform(1.0, 3.0, size=N)
    v_max = np.full(N, v0 + rng.uniform(0.0, 0.3))
    v_min = np.minimum(v_max - 2.0, v0 - 1.0)
    return v0, v_ref, grade, v_min, v_max


@pytest.mark.parametrize("kind", ["free", "u_bound", "v_bound"])
def test_mpc_matches_dense_qp_from_a_fresh_setup(kind: str) -> None:
    rng = np.random.default_rng({"free": 11, "u_bound": 12, "v_bound": 13}[kind])
    active_u = 0
    for _ in range(10):
        v0, v_ref, grade, v_min, v_max = _case(rng, kind)
        mpc = make_mpc()
        res = mpc.solve(v0, v_ref, grade, v_min, v_max)
        assert res.solved, res.status
        u_d, v_d = dense_qp(v0, v_ref, grade, v_min, v_max, np.full(N, v0))
        assert res.u_n / 1000.0 == pytest.approx(u_d[0], abs=1e-3)  # kN
        np.testing.assert_allclose(res.v_pred, v_d, atol=1e-3)
        active_u += bool(np.any(np.abs(u_d) > 2.999))
    if kind == "u_bound":
        assert active_u == 10
    if kind == "v_bound":  # the upper speed bound binds (up to the slack)
        assert np.all(v_d[-1] > v_max[-1] - 1e-6)


def test_updates_and_warm_start_give_the_fresh_solution() -> None:
    """One solver object through a sequence of different problems (only q, l, u and A's
    values updated, warm started from the last) against a fresh setup for each, and both
    against the dense QP with the linearization point the MPC used."""
    rng = np.random.default_rng(21)
    warm = make_mpc()
    kinds = ["free", "u_bound", "v_bound"] * 6
    for i, kind in enumerate(kinds):
        v0, v_ref, grade, v_min, v_max = _case(rng, kind)
        prev = warm._v_lin
        v_lin = np.full(N, v0) if prev is None else np.concatenate([[v0], prev[1:]])
        res_w = warm.solve(v0, v_ref, grade, v_min, v_max)
        assert res_w.solved, (i, res_w.status)
        u_d, v_d = dense_qp(v0, v_ref, grade, v_min, v_max, v_lin)
        assert res_w.u_n / 1000.0 == pytest.approx(u_d[0], abs=1e-3), (i, kind)
        np.testing.assert_allclose(res_w.v_pred, v_d, atol=1e-3)
        # the same QP (linearized about v0) through the updated solver and a fresh one
        warm._v_lin = None
        res_w2 = warm.solve(v0, v_ref, grade, v_min, v_max)
        res_f = make_mpc().solve(v0, v_ref, grade, v_min, v_max)
        assert res_w2.solved and res_f.solved
        assert res_w2.u_n / 1000.0 == pytest.approx(res_f.u_n / 1000.0, abs=1e-3), (i, kind)
        np.testing.assert_allclose(res_w2.v_pred, res_f.v_pred, atol=1e-3)


def test_dense_qp_of_the_test_is_the_docstrings_problem() -> None:
    """Sanity of the reference: with no bounds active and gamma = 0 the dense QP tracks
    the reference exactly (the dynamics are invertible for u)."""
    v0 = 10.0
    v_ref = np.array([10.05, 10.1, 10.12, 10.13, 10.14])
    grade = np.zeros(N)
    u, v = dense_qp(v0, v_ref, grade, np.full(N, -1e3), np.full(N, 1e3), np.full(N, v0), 0.0)
    np.testing.assert_allclose(v, v_ref, atol=1e-5)
    assert np.all(np.abs(u) < 3.0)
