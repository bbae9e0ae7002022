"""Accelerometer bias: the paper's least-squares calibration and the online bias state,
both recovering a simulated linear drift within 10 %."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tests.estimation_sim import B0, B1, rolling_map, simulate, stream
from vehicle_stack.cli import main
from vehicle_stack.estimation.bias import fit_linear_bias, measured_inclination, slope_error
from vehicle_stack.estimation.ekf import EkfNoise, GradeMapEKF
from vehicle_stack.estimation.preprocessing import InclinationMeter
from vehicle_stack.model.vehicle import G

REPLAY = Path(__file__).resolve().parents[2] / "replay"


def test_fit_linear_bias_both_forms() -> None:
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 1000.0, 5000)
    e = 0.002 + 1e-6 * t + rng.normal(0.0, 0.001, t.size)
    fit = fit_linear_bias(t, e)
    assert fit.b0_rad == pytest.approx(0.002, abs=3 * fit.b0_std_rad)
    assert fit.b_rad_per_s == pytest.approx(1e-6, abs=3 * fit.b_std_rad_per_s)
    assert fit.accel_calibration == pytest.approx((G * fit.b0_rad, G * fit.b_rad_per_s))
    paper = fit_linear_bias(t, 1e-6 * t + rng.normal(0.0, 0.001, t.size), with_offset=False)
    assert paper.b0_rad == 0.0
    assert paper.b_rad_per_s == pytest.approx(1e-6, rel=0.05)
    e[::7] = np.nan  # non-finite samples are left out, not propagated
    assert math.isfinite(fit_linear_bias(t, e).b_rad_per_s)
    with pytest.raises(ValueError, match="finite samples"):
        fit_linear_bias(t[:2], e[:2])
    with pytest.raises(ValueError, match="finite samples"):
        fit_linear_bias(np.full(10, 3.0), np.zeros(10))


@pytest.mark.parametrize("seed", [1, 2])
def test_paper_calibration_recovers_a_linear_drift(seed: int) -> None:
    gm = rolling_map()
    d = simulate(gm, seed)
    meter = InclinationMeter(0.5, 100.0, 50.0)
    trace = measured_inclination(*stream(d), meter)
    t_e, e = slope_error(trace, d.t[::10], d.s[::10], gm)
    assert t_e.size > 0.9 * trace.t.size
    fit = fit_linear_bias(t_e, e)
    b0, b1 = fit.accel_calibration
    assert b1 == pytest.approx(B1, rel=0.1)
    assert b0 == pytest.approx(B0, rel=0.1)
    # the wrong lag (none) leaves the grade in the error: a far worse fit
    lagless = slope_error(type(trace)(trace.t, trace.theta, trace.v, 0.0), d.t[::10], d.s[::10], gm)
    assert fit_linear_bias(*lagless).residual_rad > 1.5 * fit.residual_rad


def test_online_bias_state_recovers_a_linear_drift() -> None:
    gm = rolling_map()
    d = simulate(gm, 3)
    exact = EkfNoise(grade_std=0.001)  # the map is the road here
    ekf = GradeMapEKF(gm, exact, 0.0, float(d.v_wheel[0]), True, False, False)
    for k in range(1, d.t.size):
        ekf.predict(0.01, float(d.a_sensor[k]), 0.05)
        if k % 2 == 0:
            ekf.update_speed(float(d.v_wheel[k // 2]), 0.05)
    assert ekf.bias == pytest.approx(B0 + B1 * d.t[-1], rel=0.1)
    assert ekf.bias_rate == pytest.approx(B1, rel=0.1)  # the drift itself, as a state
    assert abs(ekf.x[0] - d.s[-1]) < 5.0


def test_calibrate_bias_command_on_the_bundled_hilly_drive(capsys) -> None:
    """End to end through the CAN log: against the true road the fit recovers the
    simulated drift (manifest) within 10 %."""
    log = REPLAY / "hilly-drive.blf"
    sensors = json.loads((REPLAY / "hilly-drive.manifest.json").read_text())["sensors"]
    truth = REPLAY / "hilly-drive.truth_map.csv"
    assert main(["calibrate-bias", str(log), "--map", str(truth), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    b0, b1 = out["bias_calibration"]
    assert b1 == pytest.approx(sensors["accel_bias_rate_mps2_per_s"], rel=0.1)
    assert b0 == pytest.approx(sensors["accel_offset_mps2"], rel=0.1)
    assert "bias_calibration = [" in out["config_toml"]
    assert main(["calibrate-bias", str(log), "--from", "50", "--to", "10"]) == 2
    assert "--from" in capsys.readouterr().err
    assert main(["calibrate-bias", str(REPLAY / "missing.blf")]) == 2
    assert "no such log file" in capsys.readouterr().err
