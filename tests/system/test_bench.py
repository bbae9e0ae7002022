"""The benchmark suite runs and emits every key of its results (no timing asserts)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ROW_KEYS = {"figure", "value", "unit", "baseline_name", "baseline", "ratio", "target"}
ROW_KEYS |= {"meets_target", "note"}
LONG = os.environ.get("VEHICLE_STACK_LONG_TESTS") == "1"


def run_bench(tmp_path: Path, only: str | None) -> dict:
    out = tmp_path / "results.json"
    cmd = [sys.executable, "-m", "vehicle_stack", "bench", "--quick", "--json", "--out", str(out)]
    if only:
        cmd += ["--only", only]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert json.loads(out.read_text()) == result
    return result


def check(result: dict, figures: list[str]) -> None:
    assert result["errors"] == {}
    assert set(result["figures"]) == set(figures)
    assert {"cpu", "cores", "python"} <= set(result["machine"])
    assert {"numpy", "cantools", "python-can", "osqp", "filterpy", "eclipse-zenoh"} <= set(
        result["versions"]
    )
    assert result["rows"]
    for row in result["rows"]:
        assert set(row) == ROW_KEYS
        assert row["value"] > 0


@pytest.mark.slow
def test_quick_bench_of_the_offline_figures(tmp_path: Path) -> None:
    figures = [
        "decode",
        "log_read",
        "ekf",
        "odometry",
        "mpc",
    ]  # dp_plan, replay, ...: the long test
    result = run_bench(tmp_path, ",".join(figures))
    check(result, figures)
    fig = result["figures"]
    assert fig["decode"]["batch"]["identical"]
    for fmt in (".log", ".asc", ".blf"):
        assert all(f["identical"] for f in fig["log_read"]["formats"][fmt]["files"]), fmt
    assert fig["ekf"]["max_abs_diff_vs_filterpy"] < 1e-9
    assert fig["odometry"]["max_abs_diff_vs_filterpy"] < 1e-9
    assert fig["mpc"]["n5"]["max_abs_du_fresh_n"] < 5.0  # the same QP: the same u, to OSQP's eps


@pytest.mark.skipif(not LONG, reason="VEHICLE_STACK_LONG_TESTS=1: the whole quick suite")
def test_quick_bench_of_every_figure(tmp_path: Path) -> None:
    result = run_bench(tmp_path, None)
    figures = ["decode", "log_read", "ekf", "odometry", "mpc", "dp_plan", "replay", "live_loop"]
    check(result, [*figures, "telemetry", "fleet"])
    fig = result["figures"]
    assert abs(fig["dp_plan"]["numpy_plain_cost_rel_diff"]) < 1e-6
    assert fig["telemetry"]["burst"]["lossless"]
    assert fig["replay"]["stack"]["recorded_in_mcap"] == fig["replay"]["stack"]["recorded"]
    assert fig["live_loop"]["full_load"]["processed"] > 0
    assert fig["fleet"]["same_hashes_1_and_2_workers"]


def test_unknown_figure_is_a_clear_error(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "vehicle_stack", "bench", "--only", "nope", "--out", "x.json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert proc.returncode == 2 and "unknown benchmark nope" in proc.stderr
