"""The paper-localization experiment: its rows and summary."""

from __future__ import annotations

import pytest


@pytest.mark.slow
def test_experiment_paper_localization_rows(tmp_path, capsys) -> None:
    import json

    from vehicle_stack.cli import main

    assert (
        main(["experiment", "paper-localization", "--runs", "2", "--json", "--out", str(tmp_path)])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert [r["run"] for r in out["rows"]] == [1, 2]
    for key in ("rmse_vi_m", "rmse_ekf_m", "rmse_paper_ekf_m"):
        assert all(r[key] > 0 for r in out["rows"])
    assert out["mean_rmse_vi_m"] == pytest.approx(sum(r["rmse_vi_m"] for r in out["rows"]) / 2)
    for r in out["rows"]:  # the bound (experiment bound): about 0.3 m on paper-sim
        assert 0.2 < r["bound_rmse_m"] < 0.5
        assert r["efficiency"]["paper_ekf"] == pytest.approx(
            r["rmse_paper_ekf_m"] / r["bound_rmse_m"]
        )
    assert set(out["mean_efficiency"]) == {"velocity_integration", "map_odometry", "paper_ekf"}
    assert main(["experiment", "paper-localization", "--runs", "0", "--out", str(tmp_path)]) == 2
