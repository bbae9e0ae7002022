"""``vehicle-stack demo``: the bundled drive through the whole stack (a replay with the
Zenoh recorder, its MCAP and report), a progress bar and a table of the results."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_json
from vehicle_stack.commands.replay import (
    add_replay_options,
    frames_progress,
    replay_json,
    say_what_ran,
)

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers

BUNDLED_DRIVE = Path(__file__).resolve().parents[1] / "data" / "replay" / "hilly-drive.blf"


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser("demo", help="the bundled drive through the whole stack")
    p.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    p.add_argument("--log", help="another drive instead of the bundled one")
    add_replay_options(p)
    p.add_argument("--no-record", action="store_true", help="no Zenoh recorder, MCAP, report")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    """The demo's JSON with ``--json``; otherwise the table is printed and None returned."""
    from vehicle_stack.config import load_config
    from vehicle_stack.telemetry.report import make_report

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    config = load_config(Path(args.config) if args.config else None)
    off = args.no_record or not config.telemetry.enabled
    record = None if off else out / "run.mcap"
    log_path = Path(args.log) if args.log else BUNDLED_DRIVE
    with frames_progress("demo", log_path) as progress:
        result = replay_json(args, log_path, record, progress.update_to, phase=progress.phase)
        if record is not None:
            progress.phase("drawing the report")
            drive = f"{log_path.name}, profile {result['profile']}"
            report = make_report(record, out / "report.png", drive, open_loop=True)
            result["report"] = report["out"]
    say_what_ran(result)
    summary = out / "summary.json"
    summary.write_text(json.dumps(result, indent=2) + "\n")
    result["summary"] = str(summary)
    if args.json:
        return result
    _print_demo_table(result)
    return None


def _errors(block: dict[str, float]) -> str:
    if not block:
        return "no reference in the log"
    return f"{block['rmse_m']:.2f} m / {block['final_error_m']:.2f} m"


def _recording_rows(r: dict[str, Any]) -> list[tuple[str, str]]:
    if "mcap" not in r:
        return []
    rec = r["recording"]
    return [
        ("recorded (published)", f"{rec['messages']} ({rec['published']}) messages"),
        ("mcap", f"{r['mcap']} ({rec['bytes'] / 1e6:.1f} MB)"),
        ("report", r["report"]),
    ]


def _print_demo_table(r: dict[str, Any]) -> None:
    dr = r.get("dead_reckoning", {})
    ekf = r.get("ekf", {})
    c = r["control"]
    rows = [
        ("log", r["log"]),
        (
            "frames (used / rejected)",
            f"{r['frames']} ({r['frames_used']} / {sum(r['frames_rejected'].values())})",
        ),
        ("drive duration", f"{r['duration_s']:.1f} s"),
        (f"map-aided estimator ({r['estimator']}) RMSE / final", _errors(ekf)),
        ("dead reckoning RMSE / final", _errors(dr)),
        ("commands", f"{c['commands']}  modes {c['modes']}"),
        ("MPC solve p50 / p99", f"{c['solve_us_p50']:.0f} us / {c['solve_us_p99']:.0f} us"),
        ("commanded traction energy", f"{c['energy_kwh']:.3f} kWh"),
        ("realtime factor", f"{r['realtime_factor']:.0f}x"),
        *_recording_rows(r),
        ("summary", r["summary"]),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
