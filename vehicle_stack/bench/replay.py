"""Benchmark: the whole stack on a bundled drive, recording to MCAP, against a naive one.

- stack: ``run_replay(..., record=F.mcap)`` with the default config, as
  ``vehicle-stack replay LOG --record F.mcap``: the realtime factor of the loop (the replay
  JSON's) and end to end (recorder start, drain and MCAP finish included);
- naive: the straightforward pipeline built from the same real parts: cantools
  ``db.decode_message`` per frame, filterpy's ``ExtendedKalmanFilter`` (the paper's EKF,
  Eqs. 4-6) predicting on each IMU frame and updating on each wheel-speed frame, the same
  MPC QP (Eq. 14) solved by a fresh OSQP setup every control step, and every message
  turned into JSON and put on Zenoh in the loop to a recorder process writing MCAP.

The naive one does less: no rx checks, no map matching or inclination updates, no health
or status frames. Both MCAP files are read back and counted.

Usage: ``python -m vehicle_stack.bench.replay [--quick]``.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import osqp
from filterpy.kalman import ExtendedKalmanFilter

from vehicle_stack.bench import benchlib
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.dbc_loader import load_dbc
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.control.mpc import KN, OSQP_SETTINGS, TrackingMpc
from vehicle_stack.io.logs import read_log
from vehicle_stack.model.vehicle import G
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.replay import ReplayInputs, resolve_inputs, run_replay
from vehicle_stack.telemetry.recorder import read_mcap


def stack(inputs: ReplayInputs, out: Path) -> dict[str, Any]:
    t0 = time.perf_counter()
    r = run_replay(inputs, Config(), record=out)
    wall = time.perf_counter() - t0
    return {
        "realtime_factor": r["realtime_factor"],
        "end_to_end_realtime_factor": r["duration_s"] / wall,
        "duration_s": r["duration_s"],
        "loop_wall_s": r["wall_s"],
        "end_to_end_wall_s": wall,
        "commands": r["control"]["commands"],
        "recorded": r["recording"]["messages"],
        "recorded_in_mcap": len(list(read_mcap(out))),
    }


class NaiveEkf:
    """The paper's EKF written against filterpy (x = [s, v])."""

    def __init__(self, inputs: ReplayInputs, config: Config) -> None:
        assert inputs.grade_map is not None
        self.gm = gm = inputs.grade_map
        self.nz = config.estimator.noise
        self.kf = kf = ExtendedKalmanFilter(dim_x=2, dim_z=1)
        kf.x = np.array([[config.estimator.s0_m], [0.0]])
        kf.P = np.diag([self.nz.initial_s_std_m**2, self.nz.initial_v_std_mps**2])
        self.input = {"a": 0.0, "dt": 0.0}
        self.t_imu: float | None = None

        def predict_x(u: object = 0) -> None:  # Eq. 4
            s, v = float(kf.x[0, 0]), float(kf.x[1, 0])
            dt = self.input["dt"]
            kf.x = np.array([[s + v * dt], [v + (self.input["a"] - G * gm.grade_at(s)) * dt]])

        kf.predict_x = predict_x

    def on_accel(self, t: float, a: float, std: float) -> None:
        if self.t_imu is not None and t > self.t_imu:
            dt = t - self.t_imu
            s, v = float(self.kf.x[0, 0]), float(self.kf.x[1, 0])
            tau_c = self.nz.grade_corr_m / max(abs(v), 1.0)
            q_v = std**2 * dt * dt + (G * self.nz.grade_std) ** 2 * 2.0 * tau_c * dt
            self.kf.F = np.array([[1.0, dt], [-G * self.gm.dgrade_ds_at(s) * dt, 1.0]])
            self.kf.Q = np.diag([0.0, q_v])
            self.input.update(a=a, dt=dt)
            self.kf.predict()
        self.t_imu = t

    def on_speed(self, v_m: float, std: float) -> None:
        h = np.array([[0.0, 1.0]])
        self.kf.update(np.array([[v_m]]), HJacobian=lambda x: h, Hx=lambda x: h @ x, R=std**2)


def naive(inputs: ReplayInputs, out: Path) -> dict[str, Any]:
    config = Config()
    codec = Codec(load_profile(inputs.profile))
    p = codec.profile
    db = load_dbc(p.dbc_paths()[0])
    for path in p.dbc_paths()[1:]:
        db.add_dbc_file(str(path))
    ws_id = codec.messages[p.wheel_speeds.message].frame_id
    acc_id = codec.messages[p.acceleration.message].frame_id
    assert inputs.route is not None
    refs = References(inputs.route, inputs.grade_map, inputs.plan)
    c = config.mpc
    mpc = TrackingMpc(config.vehicle, c.horizon, c.ts_s, c.gamma, c.terminal_weight, c.slack_weight)
    ekf = NaiveEkf(inputs, config)
    ws = p.wheel_speeds
    est = config.estimator
    frames = list(read_log(inputs.log))
    published = commands = 0
    with benchlib.bare_recorder(out) as declare:
        topics = {t: declare(t) for t in ("measurement", "estimate", "command")}
        t0_log = frames[0].timestamp
        next_control = 0.0
        wall0 = time.perf_counter()
        for f in frames:
            t = f.timestamp - t0_log
            values: dict[str, Any] = db.decode_message(f.arbitration_id, f.data)  # type: ignore[assignment]
            if f.arbitration_id == acc_id:
                a = float(values[p.acceleration.signal]) * p.acceleration.scale
                ekf.on_accel(t, a, est.initial_accel_std_mps2)
            elif f.arbitration_id == ws_id:
                v_m = ws.scale * (values[ws.fl] + values[ws.fr] + values[ws.rl] + values[ws.rr]) / 4
                ekf.on_speed(v_m, est.initial_wheel_std_mps)
            topics["measurement"].put(json.dumps({"t": t, **values}).encode())
            published += 1
            if t >= next_control:
                next_control += c.ts_s
                s, v = float(ekf.kf.x[0, 0]), float(ekf.kf.x[1, 0])
                pv = refs.preview(s, v, c.horizon, c.ts_s, c.min_preview_speed_mps)
                qp = mpc.build_qp(v, pv.v_ref, pv.grade, pv.v_min, pv.v_max)
                p_mat, a_mat = mpc.matrices(qp)
                solver = osqp.OSQP()
                solver.setup(
                    p_mat, qp.q, a_mat, qp.lo, qp.hi, verbose=False, polishing=True, **OSQP_SETTINGS
                )
                res = solver.solve(raise_error=False)
                u = float(res.x[0] * KN) if res.x is not None else 0.0
                topics["estimate"].put(json.dumps({"t": t, "s_m": s, "v_mps": v}).encode())
                topics["command"].put(json.dumps({"t": t, "force_n": u}).encode())
                published += 2
                commands += 1
        wall = time.perf_counter() - wall0
    duration = frames[-1].timestamp - t0_log
    recorded = len(list(read_mcap(out)))
    return {
        "realtime_factor": duration / wall,
        "wall_s": wall,
        "commands": commands,
        "published": published,
        "recorded_in_mcap": recorded,
    }


def main() -> None:
    args = benchlib.parser(__doc__).parse_args()
    log = benchlib.PAPER_SIM if args.quick else benchlib.HILLY
    inputs = resolve_inputs(log, Config())
    with tempfile.TemporaryDirectory() as tmp:
        st = stack(inputs, Path(tmp) / "stack.mcap")
        nv = naive(inputs, Path(tmp) / "naive.mcap")
    rtf = st["end_to_end_realtime_factor"]
    rows = [
        benchlib.row(
            "full-stack replay with MCAP recording, realtime factor (end to end)",
            rtf,
            "x real time",
            "naive pipeline",
            nv["realtime_factor"],
            ">= 1000x real time, >= 10x the naive pipeline",
            rtf >= 1000.0 and rtf >= 10 * nv["realtime_factor"],
            True,
            f"{log.name}; loop alone {st['realtime_factor']:.0f}x; the naive pipeline skips "
            "the rx checks, map matching and health",
        )
    ]
    benchlib.emit({"figure": "replay", "log": log.name, "stack": st, "naive": nv, "rows": rows})


if __name__ == "__main__":
    main()
