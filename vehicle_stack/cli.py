"""The ``vehicle-stack`` command (also ``python -m vehicle_stack``).

Every command that computes something takes ``--json`` and then prints exactly one JSON
object on stdout; logs go to stderr. Exit code 0 on success, 2 on bad input with a
one-line reason on stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.config import load_config
from vehicle_stack.errors import InputError
from vehicle_stack.io.logs import read_log

if TYPE_CHECKING:
    import can

# a live run keeps the last this many commands and solve times (memory flat over days;
# the health message has its own 1 s windows)
LIVE_HISTORY = 1000
BUNDLED_DRIVE = Path(__file__).resolve().parent / "data" / "replay" / "hilly-drive.blf"


def _cmd_simulate(args: argparse.Namespace) -> dict[str, Any]:
    if args.closed_loop:
        from vehicle_stack.sim.closed_loop import simulate_closed_loop

        config = load_config(Path(args.config) if args.config else None)
        plan = Path(args.plan) if args.plan else None
        return simulate_closed_loop(
            args.scenario, args.seed, Path(args.out), config, plan, args.gamma, args.position
        )
    from vehicle_stack.sim.export import simulate_to_log

    return simulate_to_log(args.scenario, args.seed, Path(args.out))


def _replay_json(
    args: argparse.Namespace,
    log_path: Path,
    record: Path | None = None,
    progress: Callable[[int], None] | None = None,
    realtime: bool = False,
    bus: can.BusABC | None = None,
) -> dict[str, Any]:
    from vehicle_stack.stack.replay import resolve_inputs, run_replay

    read_log(log_path)  # a missing or empty log is reported before anything else
    config = load_config(Path(args.config) if args.config else None)
    inputs = resolve_inputs(
        log_path,
        config,
        profile=args.profile,
        map_path=Path(args.map) if args.map else None,
        route_path=Path(args.route) if args.route else None,
        plan_path=Path(args.plan) if args.plan else None,
    )
    return run_replay(
        inputs,
        config,
        out_log=Path(args.out_log) if args.out_log else None,
        skip_bad=args.skip_bad,
        record=record or (Path(args.record) if getattr(args, "record", None) else None),
        progress=progress,
        realtime=realtime,
        bus=bus,
    )


def _cmd_run(args: argparse.Namespace) -> dict[str, Any] | None:
    """Live on a bus until SIGINT/SIGTERM (health goes to Zenoh; ``--json``: a summary on
    exit)."""
    import threading
    import time

    from vehicle_stack.can.codec import Codec
    from vehicle_stack.can.profile import load_profile
    from vehicle_stack.io.map_files import load_grade_map
    from vehicle_stack.io.route_files import load_plan, load_route
    from vehicle_stack.planning.reference import References
    from vehicle_stack.stack.live import open_bus, run_loop, stop_on_signals
    from vehicle_stack.stack.pipeline import Pipeline
    from vehicle_stack.telemetry.publisher import make_publisher

    config = load_config(Path(args.config) if args.config else None)
    codec = Codec(load_profile(args.profile or config.profile))
    grade_map = load_grade_map(Path(args.map)) if args.map else None
    route = load_route(Path(args.route)) if args.route else None
    plan = load_plan(Path(args.plan)) if args.plan else None
    refs = References(route, grade_map, plan) if route is not None else None
    bus = open_bus(args.interface, args.channel)
    publisher = make_publisher(config, Path(args.health_log) if args.health_log else None)
    pipeline = Pipeline(
        config,
        codec,
        grade_map,
        refs,
        publish=publisher.publish if publisher else None,
        history=LIVE_HISTORY,
    )
    stop = threading.Event()
    stop_on_signals(stop)
    print(f"vehicle-stack: running on {args.interface}:{args.channel}", file=sys.stderr, flush=True)
    try:
        stats = run_loop(bus, pipeline, stop)
    finally:
        bus.shutdown()
        if publisher is not None:
            publisher.close()
    summary = {
        "frames": pipeline.frames,
        "frames_used": pipeline.used,
        "frames_rejected": dict(sorted(pipeline.rejected.items())),
        "commands": pipeline.n_commands,
        "telemetry_dropped": publisher.dropped if publisher is not None else 0,
        "bus": stats.snapshot(time.monotonic()),
    }
    print(
        f"vehicle-stack: stopped: {stats.received} frames in, {stats.sent} out, "
        f"{stats.suppressed} not sent (bus down), bus errors {dict(stats.errors)}",
        file=sys.stderr,
    )
    return summary if args.json else None


def _cmd_replay(args: argparse.Namespace) -> dict[str, Any]:
    if (args.interface is None) != (args.channel is None):
        raise InputError("replay: --interface and --channel name a bus together")
    if args.interface is None:
        return _replay_json(args, Path(args.log), realtime=args.realtime)
    from vehicle_stack.stack.live import open_bus

    read_log(Path(args.log))  # a bad log is reported before the bus is opened
    bus = open_bus(args.interface, args.channel)
    try:
        return _replay_json(args, Path(args.log), realtime=args.realtime, bus=bus)
    finally:
        bus.shutdown()


def _cmd_demo(args: argparse.Namespace) -> dict[str, Any]:
    from vehicle_stack.telemetry.report import make_report

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    config = load_config(Path(args.config) if args.config else None)
    off = args.no_record or not config.telemetry.enabled
    record = None if off else out / "run.mcap"
    log_path = Path(args.log) if args.log else BUNDLED_DRIVE
    with _progress_bar(log_path, not args.json and sys.stderr.isatty()) as progress:
        result = _replay_json(args, log_path, record, progress)
    if record is not None:
        result["report"] = make_report(record, out / "report.png")["out"]
    summary = out / "summary.json"
    summary.write_text(json.dumps(result, indent=2) + "\n")
    result["summary"] = str(summary)
    if not args.json:
        _print_demo_table(result)
    return result


def _errors(block: dict[str, float]) -> str:
    if not block:
        return "no reference in the log"
    return f"{block['rmse_m']:.2f} m / {block['final_error_m']:.2f} m"


@contextlib.contextmanager
def _progress_bar(log: Path, enabled: bool) -> Iterator[Callable[[int], None]]:
    """A progress bar on stderr (tqdm) over the log's frames (total from its manifest)."""
    from tqdm import tqdm

    from vehicle_stack.stack.replay import read_manifest

    total = read_manifest(log).get("frames")
    with tqdm(
        total=total if isinstance(total, int) else None,
        unit=" frames",
        unit_scale=True,
        disable=not enabled,
        file=sys.stderr,
        desc="demo",
    ) as bar:

        def update(frames: int) -> None:
            bar.update(frames - bar.n)

        yield update


def _recording_rows(r: dict[str, Any]) -> list[tuple[str, str]]:
    if "mcap" not in r:
        return []
    rec = r["recording"]
    return [
        ("recorded (published)", f"{rec['messages']} ({rec['published']}) messages"),
        ("mcap", f"{r['mcap']} ({rec['bytes'] / 1e6:.1f} MB)"),
        ("report", r["report"]),
    ]


def _cmd_record(args: argparse.Namespace) -> dict[str, Any]:
    from vehicle_stack.telemetry.recorder import record

    tel = load_config(Path(args.config) if args.config else None).telemetry
    return record(
        Path(args.out),
        args.key or tel.recorder_key,
        args.listen or [],
        args.connect or ([] if args.listen else list(tel.recorder_connect)),
        args.flush_s if args.flush_s is not None else tel.flush_s,
        args.rotate_mb,
        args.rotate_s,
    )


def _cmd_report(args: argparse.Namespace) -> dict[str, Any]:
    from vehicle_stack.telemetry.report import make_report

    return make_report(Path(args.mcap), Path(args.out))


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
        (f"{r['estimator']} RMSE / final", _errors(ekf)),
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


def _cmd_map_build(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np

    from vehicle_stack.io.map_files import save_grade_map
    from vehicle_stack.maps.builder import build_map_report

    held = {"auto": None, "yes": True, "no": False}[args.held_altitude]
    gm, report = build_map_report(
        Path(args.track),
        spacing_m=args.spacing,
        smoothing_m=args.smoothing,
        standstill_m=args.standstill,
        held_altitude=held,
    )
    save_grade_map(Path(args.out), gm)
    return {
        "length_m": gm.length_m,
        "points": int(gm.s_m.size),
        "grade_min": float(np.min(gm.grade)),
        "grade_max": float(np.max(gm.grade)),
        "track_points": report.points,
        "invalid_points": report.invalid_points,
        "position_outliers": report.position_outliers,
        "kept_points": report.kept_points,
        "standstills": report.standstills,
        "held_altitude": report.held_altitude,
        "altitude_readings": report.altitude_readings,
        "altitude_outliers": report.altitude_outliers,
        "out": args.out,
    }


def _cmd_calibrate_bias(args: argparse.Namespace) -> dict[str, Any]:
    from vehicle_stack.commands.calibrate_bias import calibrate_bias

    return calibrate_bias(
        Path(args.log),
        load_config(Path(args.config) if args.config else None),
        Path(args.map) if args.map else None,
        args.t_from,
        args.t_to,
        with_offset=not args.no_offset,
    )


def _cmd_plan(args: argparse.Namespace) -> dict[str, Any]:
    from vehicle_stack.commands.plan import run_plan

    return run_plan(args.route, args.gamma, Path(args.out), args.map, args.ds, args.dv, args.inputs)


def _cmd_experiment(args: argparse.Namespace) -> dict[str, Any] | None:
    from vehicle_stack.experiments import render_experiment, run_experiment

    result = run_experiment(args.name, Path(args.out), args.runs)
    if args.json:
        return result
    print(render_experiment(args.name, result))
    return None


def _cmd_bench(args: argparse.Namespace) -> dict[str, Any] | None:
    """The issue-7 benchmark suite (bench/suite.py of a source checkout)."""
    import importlib.util

    suite_py = Path(__file__).resolve().parents[1] / "bench" / "suite.py"
    if not suite_py.is_file():
        raise InputError(f"{suite_py}: no bench/ here: run from a source checkout")
    sys.path.insert(0, str(suite_py.parent))  # the scripts import bench/benchlib.py
    spec = importlib.util.spec_from_file_location("vehicle_stack_bench_suite", suite_py)
    assert spec is not None and spec.loader is not None
    suite = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(suite)
    only = [n for n in (args.only or "").split(",") if n]
    try:
        out = Path(args.out) if args.out else suite_py.parent / "results.json"
        result: dict[str, Any] = suite.run(args.quick, only, out)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    if args.json:
        return result
    print(suite.table(result))
    return None


def _add_stack_inputs(p: argparse.ArgumentParser, map_default: str, route_default: str) -> None:
    """What the stack runs with: profile, grade map, route, plan, config."""
    p.add_argument("--profile", help="vehicle profile name or .toml path (default: config)")
    p.add_argument("--map", help=f"grade map CSV{map_default}")
    p.add_argument("--route", help=f"route CSV{route_default}")
    p.add_argument("--plan", help="plan CSV with v_ref(s) (default: route's v_max)")
    p.add_argument("--config", help="stack config TOML (every key optional)")


def _add_replay_options(p: argparse.ArgumentParser) -> None:
    from_manifest = " (default: the log's manifest)"
    _add_stack_inputs(p, from_manifest, from_manifest)
    p.add_argument("--out-log", help="write the stack's frames to this log (any format)")
    p.add_argument("--skip-bad", action="store_true", help="continue past unreadable records")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vehicle-stack", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging on stderr")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("demo", help="the bundled drive through the whole stack")
    p.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    p.add_argument("--log", help="another drive instead of the bundled one")
    _add_replay_options(p)
    p.add_argument("--no-record", action="store_true", help="no Zenoh recorder, MCAP, report")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("simulate", help="plant + sensors to a CAN log")
    p.add_argument("--scenario", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="log file; format from the extension")
    p.add_argument("--closed-loop", action="store_true", help="the whole stack in the loop")
    p.add_argument("--plan", help="closed loop: plan CSV with v_ref(s) (default: DP plan)")
    p.add_argument("--gamma", type=float, help="closed loop: DP plan's gamma (default 10)")
    p.add_argument(
        "--position",
        choices=("estimate", "truth", "dead_reckoning"),
        default="estimate",
        help="closed loop: the controller's position source (default: the estimator)",
    )
    p.add_argument("--config", help="closed loop: stack config TOML")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("replay", help="run the stack on a recorded log")
    p.add_argument("log")
    _add_replay_options(p)
    p.add_argument("--record", metavar="F.mcap", help="publish on Zenoh to a recorder: MCAP")
    p.add_argument(
        "--realtime", action="store_true", help="pace the frames at their log times (MessageSync)"
    )
    p.add_argument("--interface", help="send the stack's frames on this python-can interface")
    p.add_argument("--channel", help="... and channel (vcan0, can0, ...)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_replay)

    p = sub.add_parser("run", help="live on a CAN bus until SIGINT/SIGTERM")
    p.add_argument("--interface", required=True, help="python-can interface (socketcan, ...)")
    p.add_argument("--channel", required=True, help="bus channel (vcan0, can0, ...)")
    _add_stack_inputs(p, "", " (no route: no commands are computed)")
    p.add_argument("--health-log", metavar="F.jsonl", help="also append the health to a file")
    p.add_argument("--json", action="store_true", help="print a summary JSON on exit")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("record", help="Zenoh to MCAP until SIGINT/SIGTERM")
    p.add_argument("--out", required=True, metavar="F.mcap")
    p.add_argument("--connect", action="append", metavar="EP", help="endpoint (repeatable)")
    p.add_argument("--listen", action="append", metavar="EP", help="endpoint (repeatable)")
    p.add_argument("--key", help="key expression (default: config, vehicle/**)")
    p.add_argument("--flush-s", type=float, help="flush period, s (default 0.5, at most 1)")
    p.add_argument("--rotate-mb", type=float, help="start NAME.001.mcap, ... past this size")
    p.add_argument("--rotate-s", type=float, help="start a new file after this many seconds")
    p.add_argument("--config", help="stack config TOML (the telemetry section)")
    p.add_argument("--json", action="store_true", help="(the exit JSON is always printed)")
    p.set_defaults(func=_cmd_record, json=True)

    p = sub.add_parser("report", help="plots of a run, from its MCAP")
    p.add_argument("mcap", metavar="RUN.mcap")
    p.add_argument("--out", required=True, metavar="PNG")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("map", help="grade maps")
    msub = p.add_subparsers(dest="map_command", required=True)
    pb = msub.add_parser("build", help="grade map from a GPX or CSV elevation track")
    pb.add_argument("track")
    pb.add_argument("--out", required=True)
    pb.add_argument("--spacing", type=float, default=5.0, help="grid spacing, m")
    pb.add_argument("--smoothing", type=float, default=50.0, help="altitude smoothing window, m")
    pb.add_argument(
        "--standstill",
        type=float,
        default=5.0,
        help="radius of a standing car's position cloud whose drifting altitudes merge, m",
    )
    pb.add_argument(
        "--held-altitude",
        choices=("auto", "yes", "no"),
        default="auto",
        help="altitude read only where it changes (a receiver holding it); auto: detected",
    )
    pb.add_argument("--json", action="store_true")
    pb.set_defaults(func=_cmd_map_build)

    p = sub.add_parser("calibrate-bias", help="the paper's accelerometer bias fit on a drive")
    p.add_argument("log", help="a drive with the reference unit (the calibration GPS)")
    p.add_argument("--map", help="grade map CSV (default: the log's manifest)")
    p.add_argument("--from", dest="t_from", type=float, default=0.0, help="stretch start, s")
    p.add_argument("--to", dest="t_to", type=float, default=float("inf"), help="stretch end, s")
    p.add_argument("--no-offset", action="store_true", help="the paper's form b t (no b0)")
    p.add_argument("--config", help="stack config TOML (low-pass, profile)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_calibrate_bias)

    from vehicle_stack.experiments import DEFAULT_OUT, EXPERIMENTS

    p = sub.add_parser("plan", help="energy-optimal v_ref(s) by dynamic programming")
    p.add_argument("--route", required=True, help="route CSV, or a bundled route name")
    p.add_argument("--map", help="grade map CSV (default: the route's grade column)")
    p.add_argument("--gamma", type=float, required=True, help="weight of (v - v_max)^2")
    p.add_argument("--out", required=True, help="plan CSV to write")
    p.add_argument("--ds", type=float, default=10.0, help="stage length, m (default 10)")
    p.add_argument("--dv", type=float, default=0.1, help="speed grid step, m/s (default 0.1)")
    p.add_argument("--inputs", type=int, default=61, help="input grid size (default 61)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("experiment", help="reproduce one of the paper's results")
    p.add_argument("name", choices=sorted(EXPERIMENTS), help="the experiment")
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"output dir (default {DEFAULT_OUT})")
    p.add_argument("--runs", type=int, help="repeats, for experiments that have them")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_experiment)

    p = sub.add_parser("bench", help="the benchmark suite: each figure with its baseline")
    p.add_argument("--quick", action="store_true", help="short variant (fewer repeats)")
    p.add_argument("--only", help="comma-separated figures (default: all)")
    p.add_argument("--out", help="results JSON to write (default: bench/results.json)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_bench)
    return parser


def _print_result(result: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(result, sort_keys=False))
        return
    for key, value in result.items():
        print(f"{key}: {json.dumps(value) if isinstance(value, dict | list) else value}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    func: Callable[[argparse.Namespace], dict[str, Any] | None] = args.func
    try:
        result = func(args)
    except InputError as exc:
        print(f"vehicle-stack: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    if result is not None and not (args.command == "demo" and not args.json):
        _print_result(result, getattr(args, "json", False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
