"""The results table: the replay JSON flattened to one row, counts filled, Parquet + CSV."""

from __future__ import annotations

from pathlib import Path

from vehicle_stack.fleet.table import flatten, normalize, read_table, stable, write_table


def test_flatten_and_normalize(tmp_path: Path) -> None:
    replay = {
        "frames": 10,
        "frames_rejected": {"bad_dlc": 2},
        "ekf": {"rmse_m": 0.1},
        "skipped_records": [{"record": 1}],
        "inputs": {"plan": None},
    }
    assert flatten(replay) == {
        "frames": 10,
        "frames_rejected.bad_dlc": 2,
        "ekf.rmse_m": 0.1,
        "inputs.plan": None,
    }
    rows = normalize(
        [
            {"drive": "z", "ok": True, "frames": 5, "wall_s": 1.0},
            {"drive": "y", "ok": False, "error": "y.log: unreadable"},
            {"drive": "x", "ok": True, **flatten(replay), "wall_s": 2.0},
        ]
    )
    assert [r["drive"] for r in rows] == ["x", "y", "z"]
    assert rows[2]["frames_rejected.bad_dlc"] == 0  # replayed: none of that reason
    assert rows[1]["frames_rejected.bad_dlc"] is None  # failed: unknown
    assert list(rows[0])[:4] == ["drive", "log", "ok", "error"]
    parquet, csv_path = write_table(rows, tmp_path / "fleet")
    assert read_table(parquet) == rows
    assert stable(read_table(csv_path)) == stable(rows)
    assert "wall_s" not in stable(rows)[0]
