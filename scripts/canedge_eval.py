#!/usr/bin/env python3
"""The CANedge drives evaluated (docs/real-logs.md): prints JSON, or ``--markdown`` tables.

For each drive of ../shared/data/canedge-css (or DATA given): ``map track`` of the drive's
own GNSS, ``map build`` of that track, then ``replay --reference bus`` of the whole drive
(its folder of 10-minute MF4 files) and of each file alone (a known start at the file's
first valid fix), with each estimator kind. The stack's own commands, run with this
checkout's Python; nothing here is typed in by hand.

    .venv/bin/python scripts/canedge_eval.py [DATA] [--out DIR] [--markdown]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "canedge-css" / "LOG_datastore" / "3BA199E2"
KINDS = ("map_odometry", "ekf")  # velocity integration runs beside each (dead_reckoning)


def cli(*args: str) -> dict[str, Any]:
    run = subprocess.run(
        [sys.executable, "-m", "vehicle_stack", *args, "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    if run.returncode != 0:
        raise SystemExit(f"canedge_eval: {' '.join(args)}: {run.stderr.strip()}")
    result: dict[str, Any] = json.loads(run.stdout)
    return result


def replay(log: Path, grade_map: Path, config: Path) -> dict[str, Any]:
    r = cli(
        "replay", str(log), "--profile", "canedge_obd", "--map", str(grade_map),
        "--reference", "bus", "--config", str(config),
    )  # fmt: skip
    rejected = sum(r["frames_rejected"].values())
    ref = r.get("reference", {})
    return {
        "frames": r["frames"],
        "frames_used": r["frames_used"],
        "frames_rejected": r["frames_rejected"],
        "frames_accounted": r["frames_used"] + rejected == r["frames"],
        "duration_s": r["duration_s"],
        "estimate": r["ekf"],
        "velocity_integration": r["dead_reckoning"],
        "estimation": r["estimation"],
        "reference": ref,
        "coverage": ref["used"] / ref["fixes"] if ref.get("fixes") else 0.0,
    }


def evaluate(data: Path, out: Path, kinds: list[str]) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    configs = {}
    for kind in kinds:
        configs[kind] = out / f"{kind}.toml"
        configs[kind].write_text(f'[estimator]\nkind = "{kind}"\n')
    drives: dict[str, Any] = {}
    for folder in sorted(p for p in data.iterdir() if p.is_dir()):
        track, grade_map = out / f"{folder.name}.track.csv", out / f"{folder.name}.map.csv"
        t = cli("map", "track", str(folder), "--profile", "canedge_obd", "--out", str(track))
        m = cli("map", "build", str(track), "--out", str(grade_map))
        files = sorted(folder.iterdir())
        drives[folder.name] = {
            "track": t,
            "map": {k: m[k] for k in ("length_m", "grade_min", "grade_max", "kept_points")},
            "drive": {k: replay(folder, grade_map, c) for k, c in configs.items()},
            "files": {
                f.name: {k: replay(f, grade_map, c) for k, c in configs.items()} for f in files
            },
        }
    return {"data": str(data), "kinds": kinds, "drives": drives}


def _errors(block: dict[str, Any]) -> str:
    nan = float("nan")
    return " / ".join(
        f"{block.get(k, nan):.0f}" for k in ("rmse_m", "final_error_m", "max_error_m")
    )


def _row(name: str, r: dict[str, Any]) -> str:
    e, v = r["estimate"], r["velocity_integration"]
    two_sigma = e.get("within_2sigma")
    sigma = "-" if two_sigma is None else f"{two_sigma * 100:.0f} %"
    updates = r["estimation"]["updates"]
    return (
        f"| {name} | {r['duration_s'] / 60:.1f} | {_errors(e)} | {_errors(v)} | {sigma} | "
        f"{updates.get('theta', 0)} | {r['coverage'] * 100:.0f} % |"
    )


def markdown(result: dict[str, Any]) -> str:
    lines = []
    for kind in result["kinds"]:
        lines += [
            f"estimator `{kind}`:",
            "",
            "| log | min | estimate RMSE / final / max, m | velocity integration RMSE / "
            "final / max, m | estimate within 2 sigma | theta updates | GNSS fixes used |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, d in result["drives"].items():
            lines.append(_row(f"drive {name}", d["drive"][kind]))
            for fname, f in d["files"].items():
                lines.append(_row(f"&nbsp;&nbsp;{fname}", f[kind]))
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="?", type=Path, default=DATA)
    ap.add_argument("--out", type=Path, help="where tracks, maps and configs go (default: tmp)")
    ap.add_argument("--markdown", action="store_true", help="tables for docs/real-logs.md")
    ap.add_argument("--kinds", default=",".join(KINDS), help="estimator kinds, comma-separated")
    ap.add_argument("--from-json", type=Path, nargs="+", help="the tables of earlier JSON runs")
    args = ap.parse_args()
    kinds = args.kinds.split(",")
    if args.from_json:
        runs = [json.loads(p.read_text()) for p in args.from_json]
        result = runs[0]
        for run in runs[1:]:  # one run per kind: the kinds side by side
            result["kinds"] += run["kinds"]
            for name, d in run["drives"].items():
                result["drives"][name]["drive"].update(d["drive"])
                for fname, f in d["files"].items():
                    result["drives"][name]["files"][fname].update(f)
    elif args.out:
        result = evaluate(args.data, args.out, kinds)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            result = evaluate(args.data, Path(tmp), kinds)
    print(markdown(result) if args.markdown else json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
