"""``vehicle-stack plan``: the JSON and the plan CSV, a route file with a map, bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from vehicle_stack.cli import main
from vehicle_stack.io.route_files import load_plan

PLAN_KEYS = {
    "energy_kwh",
    "trip_time_s",
    "baseline_energy_kwh",
    "baseline_trip_time_s",
    "energy_saving_pct",
    "solve_s",
}


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_plan_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plan.csv"
    rc, stdout, err = run(
        capsys, "plan", "--route", "urban-12km", "--gamma", "10", "--out", str(out), "--json"
    )
    assert rc == 0, err
    data = json.loads(stdout)
    assert set(data) >= PLAN_KEYS
    assert data["bounds_hold"] is True
    assert data["energy_saving_pct"] == pytest.approx(
        100 * (1 - data["energy_kwh"] / data["baseline_energy_kwh"])
    )
    plan = load_plan(out)
    assert plan.s_m[0] == 0.0 and plan.s_m[-1] == 12000.0
    assert plan.v_ref_mps[0] == 0.0 and plan.v_ref_mps[-1] == 0.0
    assert math.isclose(plan.t_s[-1], data["trip_time_s"], rel_tol=1e-6)


def test_cli_plan_route_file_with_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A route without grade takes it from --map (the bundled replay's route and map)."""
    replay = Path(__file__).resolve().parents[2] / "replay"
    out = tmp_path / "p.csv"
    rc, stdout, err = run(
        capsys,
        "plan",
        "--route",
        str(replay / "paper-sim.route.csv"),
        "--map",
        str(replay / "paper-sim.map.csv"),
        "--gamma",
        "1",
        "--out",
        str(out),
        "--json",
        "--ds",
        "20",
        "--inputs",
        "31",
    )
    assert rc == 0, err
    data = json.loads(stdout)
    assert set(data) >= PLAN_KEYS and data["ds_m"] == 20.0 and data["inputs"] == 31


def write_route(path: Path, rows: list[str]) -> Path:
    path.write_text("s_m,v_max_mps,v_min_mps,grade\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize(
    "case",
    ["missing", "nan", "unknown_name", "negative_gamma", "no_grade", "map_too_short", "steep"],
)
def test_cli_plan_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str) -> None:
    route = tmp_path / "r.csv"
    extra: list[str] = []
    gamma = "10"
    if case == "missing":
        route = tmp_path / "nope.csv"
    elif case == "nan":
        write_route(route, ["0,10,5,0", "10,nan,5,0", "20,0,0,0"])
    elif case == "unknown_name":
        route = Path("no-such-route")
    elif case == "negative_gamma":
        write_route(route, ["0,10,5,0", "10,10,5,0", "20,0,0,0"])
        gamma = "-1"
    elif case == "no_grade":
        route.write_text("s_m,v_max_mps,v_min_mps\n0,10,5\n10,10,5\n20,0,0\n")
    elif case == "map_too_short":
        route.write_text("s_m,v_max_mps,v_min_mps\n0,10,5\n100,10,5\n200,0,0\n")
        m = tmp_path / "m.csv"
        m.write_text("s_m,altitude_m,grade\n0,0,0\n50,0,0\n")
        extra = ["--map", str(m)]
    elif case == "steep":  # 40 % up: u_max cannot even start the car
        write_route(route, ["0,10,5,0.4", "10,10,5,0.4", "20,0,0,0.4"])
    rc, stdout, err = run(
        capsys,
        "plan",
        "--route",
        str(route),
        "--gamma",
        gamma,
        "--out",
        str(tmp_path / "p.csv"),
        "--json",
        *extra,
    )
    assert rc == 2
    assert stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    if case in ("missing", "nan", "no_grade"):
        assert str(route) in lines[0]
