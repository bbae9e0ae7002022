"""The results table: one row a drive, the replay JSON's figures flattened (nested keys
joined by ``.``: ``ekf.rmse_m``, ``frames_rejected.bad_dlc``, ``control.energy_kwh``),
written as Parquet (pyarrow) and CSV."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from vehicle_stack.errors import InputError
from vehicle_stack.fleet.task import Outcome

META: tuple[str, ...] = ("drive", "log", "ok", "error", "worker", "task_wall_s")
META += ("worker_rss_mb", "started_unix", "finished_unix")
# count maps of the replay JSON: a reason a drive does not have is 0 there, not unknown
COUNT_PREFIXES = (
    "frames_rejected.",
    "counter_gaps.",
    "control.modes.",
    "estimation.updates.",
    "estimation.gated.",
    "estimation.no_fix.",
    "estimation.inputs_refused.",
)
SKIPPED = ("skipped_records", "recording", "bus")  # lists and blocks no fleet figure needs
# what depends on the machine and the moment, not on the stack's behaviour
VOLATILE = (
    "worker",
    "task_wall_s",
    "worker_rss_mb",
    "started_unix",
    "finished_unix",
    "wall_s",
    "realtime_factor",
    "control.solve_us_p50",
    "control.solve_us_p99",
    "mcap",
)


def flatten(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Scalar leaves of a JSON object, keys joined by ``.``; None stays None."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        if not prefix and key in SKIPPED:
            continue
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, f"{name}."))
        elif not isinstance(value, list):
            out[name] = value
    return out


def outcome_row(outcome: Outcome) -> dict[str, Any]:
    row: dict[str, Any] = {k: getattr(outcome, k) for k in META}
    if outcome.replay is not None:
        row.update(flatten({k: v for k, v in outcome.replay.items() if k != "log"}))
    return row


def normalize(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every row with the same columns (META first, then sorted), ordered by drive; a
    missing count is 0 on a drive that replayed, None on one that failed."""
    rows = sorted(rows, key=lambda r: str(r["drive"]))
    columns = sorted({k for r in rows for k in r} - set(META))
    out = []
    for r in rows:
        full = {k: r.get(k) for k in META}
        for c in columns:
            value = r.get(c)
            if value is None and r.get("ok") and c.startswith(COUNT_PREFIXES):
                value = 0
            full[c] = value
        out.append(full)
    return out


def write_table(rows: Sequence[dict[str, Any]], out: Path) -> tuple[Path, Path]:
    """``OUT.parquet`` and ``OUT.csv`` (``out`` without suffix); returns both paths."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(list(rows))
    parquet, csv_path = out.with_suffix(".parquet"), out.with_suffix(".csv")
    pq.write_table(table, parquet)
    pacsv.write_csv(table, csv_path)
    return parquet, csv_path


def read_table(path: Path) -> list[dict[str, Any]]:
    """A table written by ``write_table`` (``.parquet`` or ``.csv``) as rows."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    try:
        csv_file = path.suffix.lower() == ".csv"
        nulls = pacsv.ConvertOptions(strings_can_be_null=True)  # as written: "" is None
        table = pacsv.read_csv(path, convert_options=nulls) if csv_file else pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as exc:
        raise InputError(f"{path}: unreadable table: {exc}") from None
    rows: list[dict[str, Any]] = table.to_pylist()
    if rows and "drive" not in rows[0]:
        raise InputError(f"{path}: not a fleet table (no drive column)")
    return rows


def stable(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows without the VOLATILE columns: what two runs of the same drives share."""
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]
