"""The paper's EKF ([s, v], Eqs. 4-6) against filterpy's ExtendedKalmanFilter on a drive.

Every predict and update the stack's filter makes on the bundled paper-sim drive is
replayed into filterpy, with the process model, Jacobians and noise written out here
from the paper; states and covariances must agree to 1e-9.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.estimation.ekf import GradeMapEKF
from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.io.logs import read_log
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.model.vehicle import G
from vehicle_stack.stack.pipeline import Pipeline

REPLAY = Path(__file__).resolve().parents[2] / "replay"


class Recorder(GradeMapEKF):
    """The stack's EKF, logging each operation with its inputs."""

    ops: list[tuple]

    def predict(self, dt: float, a_sensor: float, accel_std: float) -> None:
        self.ops.append(("predict", dt, a_sensor, accel_std))
        super().predict(dt, a_sensor, accel_std)

    def _update(self, y, H, r, force=False):
        if not self.ops:  # the estimator starts the filter at the first wheel speed
            self.ops.append(("start", self.x.copy()))
        inn = super()._update(y, H, r, force)
        self.ops.append(("update", y, H.copy(), r, inn.accepted, self.x.copy(), self.P.copy()))
        return inn


@pytest.mark.slow
def test_paper_ekf_agrees_with_filterpy_on_a_whole_drive() -> None:
    log = REPLAY / "paper-sim.log"
    gm = load_grade_map(REPLAY / "paper-sim.map.csv")
    cfg = Config(estimator=EstimatorConfig(kind="ekf", map_matching=False, theta_updates=True))
    pipeline = Pipeline(cfg, Codec(load_profile("vehicle_stack")), gm, None)
    est = pipeline.estimator
    assert est.filter is not None and est.filter.n == 2
    rec = Recorder(gm, cfg.estimator.noise, cfg.estimator.s0_m, 0.0, False, False, False)
    rec.ops = []
    est.filter = rec
    for frame in read_log(log):
        pipeline.process(frame)

    nz = cfg.estimator.noise
    ref = ExtendedKalmanFilter(dim_x=2, dim_z=1)
    ref.x = np.array([[cfg.estimator.s0_m], [0.0]])
    ref.P = np.diag([nz.initial_s_std_m**2, nz.initial_v_std_mps**2])
    state = {"dt": 0.0, "a": 0.0}

    def predict_x(u: object = 0) -> None:  # Eq. 4
        s, v = float(ref.x[0, 0]), float(ref.x[1, 0])
        ref.x = np.array(
            [[s + v * state["dt"]], [v + (state["a"] - G * gm.grade_at(s)) * state["dt"]]]
        )

    ref.predict_x = predict_x
    n_pred = n_upd = 0
    worst = 0.0
    for op in rec.ops:
        if op[0] == "start":
            ref.x = op[1].reshape(2, 1).copy()
        elif op[0] == "predict":
            _, dt, a, accel_std = op
            s, v = float(ref.x[0, 0]), float(ref.x[1, 0])
            tau_c = nz.grade_corr_m / max(abs(v), 1.0)
            q_v = accel_std**2 * dt * dt + (G * nz.grade_std) ** 2 * 2.0 * tau_c * dt
            ref.F = np.array([[1.0, dt], [-G * gm.dgrade_ds_at(s) * dt, 1.0]])
            ref.Q = np.diag([0.0, q_v])
            state["dt"], state["a"] = dt, a
            ref.predict()
            n_pred += 1
        else:
            _, y, H, r, accepted, x_after, P_after = op
            if accepted:
                z_pred = float(H @ ref.x[:, 0])
                ref.update(
                    np.array([[y + z_pred]]),
                    HJacobian=lambda x, H=H: H.reshape(1, 2),
                    Hx=lambda x, H=H: np.array([[float(H @ x[:, 0])]]),
                    R=np.array([[r]]),
                )
                n_upd += 1
            worst = max(
                worst,
                float(np.max(np.abs(ref.x[:, 0] - x_after))),
                float(np.max(np.abs(ref.P - P_after))),
            )
            # continue from the stack's exact state, so that rounding cannot accumulate
            # (and the start, where the estimator sets v from the first wheel speed)
            ref.x = x_after.reshape(2, 1).copy()
            ref.P = P_after.copy()
    assert n_pred > 20000 and n_upd > 10000
    assert worst < 1e-9, worst
    assert math.isfinite(worst)
