"""``vehicle-stack map assess``: the JSON per 100 m stretch, the flat-road rule, the exact
map against the stated error, the sensors from a profile or a config, bad input, the PNG."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vehicle_stack.can.profile import load_profile
from vehicle_stack.can.sensor_spec import sensor_spec
from vehicle_stack.cli import main
from vehicle_stack.config import Config
from vehicle_stack.io.map_files import save_grade_map
from vehicle_stack.io.route_files import save_route
from vehicle_stack.maps.grade_map import GradeMap
from vehicle_stack.planning.route import Route

KEYS = {
    "map",
    "length_m",
    "speed_kmh",
    "sensors",
    "priors",
    "map_error",
    "outage_km",
    "chosen_outage_km",
    "stretch_m",
    "no_help_ratio",
    "step_s",
    "sigma_velocity_integration_m",
    "stretches_judged",
    "stretches_to_avoid",
    "avoid_ranges_m",
    "median_sigma_m",
    "median_sigma_exact_map_m",
    "stretches",
    "compute_s",
    "out",
}
ROW_KEYS = {
    "s_m",
    "grade_mean",
    "grade_range",
    "sigma_m",
    "sigma_exact_map_m",
    "ratio_to_vi",
    "avoid",
}
LENGTH_M = 2500.0
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _map(tmp_path: Path, grade_fn: Any, name: str) -> Path:
    s = np.arange(0.0, LENGTH_M + 1e-9, 5.0)
    grade = grade_fn(s)
    z = np.concatenate([[0.0], np.cumsum(0.5 * (grade[1:] + grade[:-1]) * 5.0)])
    path = tmp_path / name
    save_grade_map(path, GradeMap(s, z, grade))
    return path


@pytest.fixture(scope="module")
def hilly_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """2.5 km of hills: waves of 300 and 700 m, grades within +-6 %."""
    return _map(
        tmp_path_factory.mktemp("assess"),
        lambda s: 0.04 * np.sin(2 * np.pi * s / 700.0) + 0.02 * np.sin(2 * np.pi * s / 300.0),
        "hilly.csv",
    )


def assess(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, Any, str]:
    rc = main(["map", "assess", *args, "--json"])
    out = capsys.readouterr()
    return rc, (json.loads(out.out) if rc == 0 else out.out), out.err


def test_json_keys_and_one_row_per_stretch(
    hilly_map: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, data, err = assess(capsys, str(hilly_map), "--out", str(tmp_path / "a.png"))
    assert rc == 0, err
    assert set(data) == KEYS
    assert data["outage_km"] == [0.5, 1.0, 2.0, 5.0] and data["chosen_outage_km"] == 1.0
    rows = data["stretches"]
    assert [r["s_m"] for r in rows] == [100.0 * k for k in range(25)]
    for r in rows:
        assert set(r) == ROW_KEYS
        assert len(r["sigma_m"]) == len(r["sigma_exact_map_m"]) == 4
        for km, sig in zip(data["outage_km"], r["sigma_m"], strict=True):
            # a number where the outage fits on the map, null where it runs off it
            assert (sig is None) == (r["s_m"] + 1000.0 * km > LENGTH_M)
    assert data["stretches_judged"] == 16  # starts 0..1500 m: 1 km fits
    # the hills locate the car: the map helps from every start
    assert data["stretches_to_avoid"] == 0
    # the defaults as documented: the stack's bus, the config's [estimator.noise]
    assert data["sensors"]["profile"] == "vehicle_stack" and data["sensors"]["config"] is None
    nz = Config().estimator.noise
    assert data["priors"]["eps_std"] == nz.initial_eps_std
    assert data["map_error"] == {"grade_std": nz.grade_std, "corr_m": nz.grade_corr_m}
    assert data["step_s"] == 0.5


def test_flat_map_is_flagged_everywhere_and_grows_as_velocity_integration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flat = _map(tmp_path, np.zeros_like, "flat.csv")
    rc, data, err = assess(capsys, str(flat), "--out", str(tmp_path / "f.png"))
    assert rc == 0, err
    judged = [r for r in data["stretches"] if r["ratio_to_vi"] is not None]
    assert len(judged) == data["stretches_judged"] == data["stretches_to_avoid"] == 16
    assert all(r["avoid"] for r in judged)
    assert data["avoid_ranges_m"] == [[0.0, 1600.0]]
    vi = data["sigma_velocity_integration_m"]
    for r in judged:
        for sig, sig_vi in zip(r["sigma_m"], vi, strict=True):
            if sig is not None:
                assert sig == pytest.approx(sig_vi, rel=1e-3)
    # velocity integration's growth: the start's std and the scale prior times distance
    pr = data["priors"]
    for km, sig_vi in zip(data["outage_km"], vi, strict=True):
        assert sig_vi == pytest.approx(
            math.hypot(pr["s_std_m"], pr["eps_std"] * 1000 * km), rel=0.01
        )


def test_exact_map_is_at_most_the_stated_error(
    hilly_map: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, data, err = assess(capsys, str(hilly_map), "--out", str(tmp_path / "a.png"))
    assert rc == 0, err
    pairs = [
        (exact, stated)
        for r in data["stretches"]
        for exact, stated in zip(r["sigma_exact_map_m"], r["sigma_m"], strict=True)
        if stated is not None
    ]
    assert pairs and all(exact <= stated * (1 + 1e-9) for exact, stated in pairs)
    # and on this road the map's 0.8 % error is most of the sigma
    assert data["median_sigma_exact_map_m"][1] < 0.5 * data["median_sigma_m"][1]


def test_config_sets_priors_and_map_error(
    hilly_map: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "car.toml"
    cfg.write_text(
        'profile = "canedge_obd"\n[estimator.noise]\ninitial_eps_std = 0.02\ngrade_std = 0.0\n'
    )
    rc, data, err = assess(
        capsys, str(hilly_map), "--sensors", str(cfg), "--out", str(tmp_path / "c.png")
    )
    assert rc == 0, err
    assert data["sensors"]["profile"] == "canedge_obd" and data["sensors"]["config"] == str(cfg)
    assert data["sensors"]["wheel_signals"] == 1  # one OBD speed stands for four wheels
    assert data["sensors"]["degraded"] == ["wheel_speed_rate", "wheel_speed_step", "accel_step"]
    assert data["sigma_velocity_integration_m"][1] == pytest.approx(20.0, rel=0.01)
    for r in data["stretches"]:  # the map exact: both the same
        assert r["sigma_m"] == r["sigma_exact_map_m"]


def test_a_route_with_grade_is_a_map(
    hilly_map: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    s = np.arange(0.0, 1200.0 + 1e-9, 10.0)
    route_path = tmp_path / "route.csv"
    save_route(
        route_path, Route(s, np.full(s.size, 14.0), np.full(s.size, 7.0), 0.03 * np.sin(s / 100.0))
    )
    rc, data, err = assess(
        capsys, str(route_path), "--outage-km", "0.5", "--out", str(tmp_path / "r.png")
    )
    assert rc == 0, err
    assert data["length_m"] == 1200.0 and len(data["stretches"]) == 12


def test_sensor_spec_of_profiles() -> None:
    genesis = sensor_spec(load_profile("hyundai_genesis"))
    assert (genesis.wheel_rate_hz, genesis.imu_rate_hz, genesis.wheel_signals) == (50.0, 100.0, 4)
    assert genesis.wheel_step_mps == pytest.approx(0.03125 / 3.6)
    assert genesis.accel_step_mps2 == pytest.approx(0.01)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (("no-such-map.csv",), "no-such-map.csv"),
        (("HILLY", "--outage-km", "3"), "--outage-km must be at most the map's length (2.50 km)"),
        (("HILLY", "--outage-km", "0"), "--outage-km must be > 0, got 0"),
        (("HILLY", "--sensors", "no_such_car"), "unknown profile 'no_such_car'"),
    ],
)
def test_bad_input_exit_2_one_line(
    args: tuple[str, ...],
    expected: str,
    hilly_map: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = [str(hilly_map) if a == "HILLY" else a for a in args]
    png = tmp_path / "bad.png"
    rc, _, err = assess(capsys, *argv, "--out", str(png))
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and expected in err
    assert not png.exists()


def test_png_is_written_and_valid(
    hilly_map: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import matplotlib.image

    png = tmp_path / "hilly.png"
    rc = main(["map", "assess", str(hilly_map), "--outage-km", "0.5", "--out", str(png)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "sigma after 0.5 / 1 / 2 / 5 km" in out and f"figure: {png}" in out
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    image = matplotlib.image.imread(png)
    assert image.shape[0] > 300 and image.shape[1] > 600
