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
from vehicle_stack.estimation.ekf import FilterpyEKF, GradeMapEKF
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


def _run_ekf(
    backend: str, cfg_extra: dict[str, object], frames: int
) -> tuple[Pipeline, np.ndarray]:
    """The first ``frames`` of the paper-sim drive through the pipeline with the EKF on
    ``backend``: the filter's state and covariance after every frame."""
    gm = load_grade_map(REPLAY / "paper-sim.map.csv")
    cfg = Config(estimator=EstimatorConfig(kind="ekf", backend=backend, **cfg_extra))
    pipeline = Pipeline(cfg, Codec(load_profile("vehicle_stack")), gm, None)
    states = []
    for frame in list(read_log(REPLAY / "paper-sim.log"))[:frames]:
        pipeline.process(frame)
        f = pipeline.estimator.filter
        states.append(np.concatenate((f.x, f.P.ravel())))
    return pipeline, np.array(states)


@pytest.mark.parametrize(
    ("extra", "frames"),
    [
        ({"map_matching": False}, 10**9),  # the whole drive (37299 frames)
        ({"estimate_bias": True, "estimate_scale": True, "estimate_grade_error": True}, 8000),
    ],
    ids=["paper-whole-drive", "all-states-and-fixes"],
)
def test_filterpy_backend_is_the_same_filter(extra: dict[str, object], frames: int) -> None:
    """``estimator.backend = "filterpy"``: filterpy's ExtendedKalmanFilter makes every
    predict and update of the same model; on the whole drive the states and covariances
    agree with the stack's filter to 1e-9, and so do the published counts."""
    fast, x_fast = _run_ekf("numpy", extra, frames)
    slow, x_slow = _run_ekf("filterpy", extra, frames)
    assert isinstance(slow.estimator.filter, FilterpyEKF)
    assert type(fast.estimator.filter) is GradeMapEKF
    assert x_fast.shape == x_slow.shape and x_fast.shape[0] == min(frames, 37299)
    np.testing.assert_allclose(x_slow, x_fast, rtol=0.0, atol=1e-9)
    assert (slow.used, dict(slow.rejected)) == (fast.used, dict(fast.rejected))


def test_filterpy_backend_is_a_config_choice_and_imported_lazily(tmp_path: Path) -> None:
    import subprocess
    import sys

    toml = tmp_path / "c.toml"
    toml.write_text('[estimator]\nkind = "ekf"\nbackend = "filterpy"\n')
    code = (
        "import sys\nfrom pathlib import Path\n"
        "from vehicle_stack.config import load_config\n"
        "import vehicle_stack.stack.pipeline\n"
        "assert 'filterpy' not in sys.modules, 'filterpy imported eagerly'\n"
        f"c = load_config(Path({str(toml)!r}))\n"
        "print(c.estimator.backend)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "filterpy"
    with pytest.raises(ValueError, match='needs kind = "ekf"'):
        EstimatorConfig(kind="map_odometry", backend="filterpy")
    with pytest.raises(ValueError, match="backend 'scipy' is not one of numpy, filterpy"):
        EstimatorConfig(kind="ekf", backend="scipy")
