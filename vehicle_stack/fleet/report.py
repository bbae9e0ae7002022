"""The fleet report PNG: distributions of position error, energy, realtime factor and
rejections over the drives, and the worst drives by name."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

WORST = 5
PANELS = (
    ("ekf.rmse_m", "EKF position RMSE (m)"),
    ("control.energy_kwh", "traction energy (kWh)"),
    ("realtime_factor", "realtime factor (log s / wall s)"),
    ("frames_rejected", "frames rejected"),
)


def rejected(row: dict[str, Any]) -> float:
    return float(
        sum(v for k, v in row.items() if k.startswith("frames_rejected.") and v is not None)
    )


def value(row: dict[str, Any], column: str) -> float | None:
    if column == "frames_rejected":
        return rejected(row)
    v = row.get(column)
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def worst_drives(rows: Sequence[dict[str, Any]], n: int = WORST) -> list[str]:
    """Failed drives first, then by EKF position RMSE, largest first."""
    failed = [str(r["drive"]) for r in rows if not r.get("ok")]
    ok = [r for r in rows if r.get("ok") and value(r, "ekf.rmse_m") is not None]
    ok.sort(key=lambda r: -(value(r, "ekf.rmse_m") or 0.0))
    lines = [f"{d}: failed" for d in failed]
    lines += [f"{r['drive']}: RMSE {value(r, 'ekf.rmse_m'):.3f} m" for r in ok]
    return lines[:n]


def write_report(rows: Sequence[dict[str, Any]], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r.get("ok")]
    fig, axes = plt.subplots(1, len(PANELS) + 1, figsize=(18, 3.6))
    for ax, (column, title) in zip(axes, PANELS, strict=False):
        values = [v for r in ok if (v := value(r, column)) is not None]
        if values:
            ax.hist(values, bins=min(20, max(3, len(values))))
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("drives")
    axes[-1].axis("off")
    axes[-1].set_title(f"worst drives ({len(rows) - len(ok)} of {len(rows)} failed)", fontsize=9)
    axes[-1].text(
        0.0,
        1.0,
        "\n".join(worst_drives(rows)) or "none",
        va="top",
        family="monospace",
        fontsize=8,
        transform=axes[-1].transAxes,
    )
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
