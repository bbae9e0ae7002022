"""Tracking MPC of the paper (Low-Level Controller, Eq. 14), solved with OSQP.

min  sum_{k=1..N-1} (v_k - v_ref,k)^2 + W (v_N - v_ref,N)^2 + gamma sum_k u_k^2 + rho sum e_k^2
s.t. v_{k+1} = v_k + Ts/m (u_k - F_airdrag(v_k) - F_rolling(p_k) - F_gravity(p_k))  (Eq. 7)
     u_min <= u_k <= u_max,   v_min,k - e_k <= v_k <= v_max,k + e_k,  e_k >= 0

The drag is linearized about the previous solution's predicted speeds (successive
linearization); v_ref and the grade p come from the route, projected from space to time
at constant speed over the horizon. The force is in kN inside the QP (OSQP converges far
better scaled; see LIBRARY-NOTES). OSQP is set up once; each step only updates q, l, u
and the values of A, and is warm started; polishing gives the exact active-set solution
(without it a warm start from a different problem could stop a few N off).

Offset-free tracking: the prior map's grade is off by about 0.8 % (100 N) and the car
holds at standstill, so the model alone leaves a steady offset, and at a stop on a map
error it can stay parked (the model says a small force already moves it). A force
disturbance d_k (N, resistive) is added to the model, integrated from the one-step
prediction error: d += gain m (v_pred - v_measured) / Ts, clamped to +-d_max; it is not
updated while the car stands and the prediction says it should (v <= 0 both). With
``disturbance_gain = 0`` the QP is exactly the one above.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import osqp
import scipy.sparse as sp

from vehicle_stack.model.vehicle import VehicleParams

Array = npt.NDArray[np.float64]
KN = 1000.0


OSQP_SETTINGS = {"eps_abs": 1e-5, "eps_rel": 1e-5, "max_iter": 4000}


@dataclass(frozen=True)
class QpData:
    """One step's QP in OSQP's form: min z'Pz/2 + q'z  s.t.  lo <= A z <= hi."""

    q: Array
    lo: Array
    hi: Array
    ax: Array  # values of A in CSC order


@dataclass(frozen=True)
class MpcResult:
    u_n: float  # first input, N (clipped to the limits)
    status: str
    solved: bool
    iterations: int
    v_pred: Array  # v_1..v_N


class TrackingMpc:
    def __init__(
        self,
        vehicle: VehicleParams,
        horizon: int,
        ts_s: float,
        gamma: float,
        terminal_weight: float,
        slack_weight: float,
        disturbance_gain: float = 0.05,
        disturbance_max_n: float = 600.0,
    ) -> None:
        if horizon < 1:
            raise ValueError("horizon must be >= 1")
        self.p = vehicle
        self.n = n = horizon
        self.ts = ts_s
        w = np.ones(n)
        w[-1] = terminal_weight
        self._w = w
        # z = [u_0..u_{N-1}, v_1..v_N, e_1..e_N]
        p_diag = np.concatenate([np.full(n, 2.0 * gamma), 2.0 * w, np.full(n, 2.0 * slack_weight)])
        self._P = sp.diags(p_diag, format="csc")
        rows, cols = [], []
        # dynamics rows 0..n-1: v_{k+1} - alpha_k v_k - beta u_k = c_k
        for k in range(n):
            rows += [k, k]
            cols += [n + k, k]  # v_{k+1}, u_k
            if k > 0:
                rows.append(k)
                cols.append(n + k - 1)  # v_k
        # u bounds rows n..2n-1; v upper rows 2n..3n-1; v lower rows 3n..4n-1; e >= 0 rows 4n..5n-1
        for k in range(n):
            rows.append(n + k)
            cols.append(k)
        for k in range(n):
            rows += [2 * n + k, 2 * n + k]
            cols += [n + k, 2 * n + k]
        for k in range(n):
            rows += [3 * n + k, 3 * n + k]
            cols += [n + k, 2 * n + k]
        for k in range(n):
            rows.append(4 * n + k)
            cols.append(2 * n + k)
        self._rows = np.asarray(rows)
        self._cols = np.asarray(cols)
        order = sp.csc_matrix(
            (np.arange(1, len(rows) + 1, dtype=float), (self._rows, self._cols)),
            shape=(5 * n, 3 * n),
        )
        perm = order.data.astype(int) - 1  # csc data order -> our entry order
        # entries of dynamics row k: v_{k+1}, u_k (1, -beta), then v_k (-alpha_k) if k >= 1
        beta = KN * ts_s / vehicle.mass_kg
        dyn = np.concatenate([[1.0, -beta], np.tile([1.0, -beta, 0.0], n - 1)])
        const = np.concatenate([dyn, np.ones(n), np.tile([1.0, -1.0], n), np.ones(3 * n)])
        self._a_const = const[perm]
        self._a_alpha = np.argsort(perm)[3 * np.arange(1, n) + 1]
        # the bounds' constant rows (u limits, one-sided v bounds, e >= 0); each step
        # writes the dynamics rows and the v bounds into copies
        inf = np.full(n, np.inf)
        u_lo, u_hi = np.full(n, vehicle.u_min_n / KN), np.full(n, vehicle.u_max_n / KN)
        self._lo0 = np.concatenate([np.zeros(n), u_lo, -inf, np.zeros(n), np.zeros(n)])
        self._hi0 = np.concatenate([np.zeros(n), u_hi, np.zeros(n), inf, inf])
        self._v_lin: Array | None = None
        self._solver: osqp.OSQP | None = None
        self.disturbance_gain = disturbance_gain
        self.disturbance_max_n = disturbance_max_n
        self.disturbance_n = 0.0

    def _a_values(self, v_lin: Array) -> Array:
        """Values of A in CSC order: the constant entries, and -alpha_k of Eq. 7's
        drag linearization at the v_k entries of the dynamics rows k >= 1."""
        p = self.p
        alpha = 1.0 - self.ts * 2.0 * p.drag_factor * v_lin / p.mass_kg
        vals = self._a_const.copy()
        vals[self._a_alpha] = -alpha[1:]
        return vals

    def matrices(self, qp: QpData) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """P and A of the QP (A with the values ``qp.ax``, CSC order as OSQP's update)."""
        a = sp.csc_matrix(
            (np.empty(self._rows.size), (self._rows, self._cols)), shape=(5 * self.n, 3 * self.n)
        )
        a.data[:] = qp.ax
        return self._P, a

    def build_qp(self, v0: float, v_ref: Array, grade: Array, v_min: Array, v_max: Array) -> QpData:
        """This step's QP (Eq. 14) from measured speed v0; advances the disturbance
        estimate. ``solve`` is ``solve_qp(build_qp(...))``."""
        n, p, ts = self.n, self.p, self.ts
        v0 = max(float(v0), 0.0)
        prev = self._v_lin  # successive linearization about the last prediction, shifted
        if prev is not None and self.disturbance_gain > 0.0 and (v0 > 0.0 or prev[0] > 0.0):
            d = self.disturbance_n + self.disturbance_gain * p.mass_kg * (prev[0] - v0) / ts
            self.disturbance_n = min(max(d, -self.disturbance_max_n), self.disturbance_max_n)
        v_lin = np.full(n, v0) if prev is None else np.concatenate([[v0], prev[1:]])
        alpha = 1.0 - ts * 2.0 * p.drag_factor * v_lin / p.mass_kg
        resist = p.mass_kg * p.g * (p.rolling_coefficient * np.sqrt(1.0 - grade**2) + grade)
        resist = resist + self.disturbance_n
        c = ts / p.mass_kg * (p.drag_factor * v_lin**2 - resist)
        eq = c.copy()
        eq[0] += alpha[0] * v0
        q = np.zeros(3 * n)
        q[n : 2 * n] = -2.0 * self._w * v_ref
        lo, hi = self._lo0.copy(), self._hi0.copy()
        lo[:n] = hi[:n] = eq
        lo[3 * n : 4 * n] = v_min
        hi[2 * n : 3 * n] = v_max
        return QpData(q, lo, hi, self._a_values(v_lin))

    def solve(self, v0: float, v_ref: Array, grade: Array, v_min: Array, v_max: Array) -> MpcResult:
        """One MPC step from measured speed v0 over the previewed v_ref, grade and bounds."""
        return self.solve_qp(self.build_qp(v0, v_ref, grade, v_min, v_max))

    def solve_qp(self, qp: QpData) -> MpcResult:
        """Solve this step's QP: OSQP set up on the first call, then updated and warm
        started."""
        n, p = self.n, self.p
        if self._solver is None:
            p_mat, a_mat = self.matrices(qp)
            self._solver = osqp.OSQP()
            self._solver.setup(
                p_mat,
                qp.q,
                a_mat,
                qp.lo,
                qp.hi,
                verbose=False,
                warm_starting=True,
                polishing=True,  # exact active-set solution: see tests/control/test_mpc_dense.py
                **OSQP_SETTINGS,
            )
        else:
            self._solver.update(q=qp.q, l=qp.lo, u=qp.hi, Ax=qp.ax)
        res = self._solver.solve(raise_error=False)
        status = str(res.info.status)
        solved = status == "solved"
        x = res.x
        if not solved or x is None or not np.all(np.isfinite(x)):
            self._v_lin = None
            return MpcResult(0.0, status, False, int(res.info.iter), np.full(n, np.nan))
        u = float(np.clip(x[0] * KN, p.u_min_n, p.u_max_n))
        self._v_lin = np.asarray(x[n : 2 * n], dtype=float)
        return MpcResult(u, status, True, int(res.info.iter), self._v_lin.copy())
