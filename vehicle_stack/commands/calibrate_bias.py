"""``vehicle-stack calibrate-bias LOG``: the paper's bias calibration on a recorded drive.

The log goes through the stack's own receive path (counters, checksums, timestamps: the
same frames the estimator would use); the reference unit stands in for the calibration
drive's GPS. The maths is estimation/bias.py. Times are seconds since the log's first
frame, the time base of ``estimator.bias_calibration``.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._options import add_json, nonneg_float, positive_float
from vehicle_stack.errors import InputError

if TYPE_CHECKING:
    from vehicle_stack.commands import Subparsers
    from vehicle_stack.config import Config


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate-bias", help="the paper's accelerometer bias fit on a drive"
    )
    p.add_argument("log", help="a drive with the reference unit (the calibration GPS)")
    p.add_argument("--map", help="grade map CSV (default: the log's manifest)")
    p.add_argument("--from", dest="t_from", type=nonneg_float, default=0.0, help="stretch start, s")
    p.add_argument(
        "--to", dest="t_to", type=positive_float, default=float("inf"), help="stretch end, s"
    )
    p.add_argument("--no-offset", action="store_true", help="the paper's form b t (no b0)")
    p.add_argument("--config", help="stack config TOML (low-pass, profile)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from vehicle_stack.config import load_config

    return calibrate_bias(
        Path(args.log),
        load_config(Path(args.config) if args.config else None),
        Path(args.map) if args.map else None,
        args.t_from,
        args.t_to,
        with_offset=not args.no_offset,
    )


def calibrate_bias(
    log: Path,
    config: Config,
    map_path: Path | None = None,
    t_from_s: float = 0.0,
    t_to_s: float = math.inf,
    with_offset: bool = True,
) -> dict[str, Any]:
    """Fit e_slope(t) ~ b0 + b t on [t_from_s, t_to_s] of the log against the map (default:
    the log's manifest map). Returns the fit and the config keys to use it."""
    import numpy as np

    from vehicle_stack.estimation.bias import fit_linear_bias, measured_inclination, slope_error
    from vehicle_stack.estimation.preprocessing import InclinationMeter
    from vehicle_stack.io.logs import read_log
    from vehicle_stack.io.progress import Progress
    from vehicle_stack.messages import Acceleration, ReferencePosition, WheelSpeeds
    from vehicle_stack.stack.build import StackInputs, build_pipeline
    from vehicle_stack.stack.replay import read_manifest, resolve_inputs

    if not 0.0 <= t_from_s < t_to_s:
        raise InputError("the calibration stretch needs 0 <= --from < --to")
    if not log.is_file():
        raise InputError(f"{log}: no such log file")
    inputs = resolve_inputs(log, config, map_path=map_path)
    if inputs.grade_map is None:
        raise InputError(f"{log}: no grade map (give --map, or a log with a manifest)")
    quiet = replace(
        config, estimator=replace(config.estimator, kind="dead_reckoning", start="known")
    )
    samples: list[tuple[float, bool, float]] = []
    ref_t: list[float] = []
    ref_s: list[float] = []

    def collect(_topic: str, m: object) -> None:
        if isinstance(m, Acceleration):
            samples.append((m.t, True, m.a_sensor))
        elif isinstance(m, WheelSpeeds):
            samples.append((m.t, False, m.v_m))
        elif isinstance(m, ReferencePosition) and m.valid:
            ref_t.append(m.t)
            ref_s.append(m.s_m)

    # the receive path only: no map, no route
    pipeline = build_pipeline(quiet, StackInputs(inputs.codec), publish=collect)
    codec = pipeline.codec
    total = read_manifest(inputs.log).get("frames")
    with Progress("calibrate-bias", total if isinstance(total, int) else None, "frames") as bar:
        for frame in read_log(inputs.log):
            pipeline.process(frame)
            if pipeline.frames % 10_000 == 0:
                bar.update_to(pipeline.frames)
            if pipeline.clock > t_to_s + 5.0:
                break
        bar.update_to(pipeline.frames)
    if len(ref_t) < 2:
        raise InputError(f"{log}: no reference positions to calibrate against")
    t = np.array([x[0] for x in samples])
    keep = (t >= t_from_s) & (t <= t_to_s)
    est = config.estimator
    meter = InclinationMeter(
        est.lowpass_cutoff_hz,
        codec.rate_hz(codec.profile.acceleration.message, 100.0),
        codec.rate_hz(codec.profile.wheel_speeds.message, 50.0),
    )
    trace = measured_inclination(
        t[keep],
        np.array([x[1] for x in samples])[keep],
        np.array([x[2] for x in samples])[keep],
        meter,
    )
    order = np.argsort(ref_t, kind="stable")
    t_e, e = slope_error(
        trace, np.asarray(ref_t)[order], np.asarray(ref_s)[order], inputs.grade_map, est.moving_mps
    )
    try:
        fit = fit_linear_bias(t_e, e, with_offset)
    except ValueError as exc:
        raise InputError(f"{log}: {exc} (is the vehicle moving on the map?)") from None
    b0, b1 = fit.accel_calibration
    return {
        "log": str(log),
        "map": inputs.files["map"],
        "form": "b0 + b t" if with_offset else "b t",
        "b0_rad": fit.b0_rad,
        "b_rad_per_s": fit.b_rad_per_s,
        "b0_std_rad": fit.b0_std_rad,
        "b_std_rad_per_s": fit.b_std_rad_per_s,
        "residual_rad": fit.residual_rad,
        "samples": fit.samples,
        "stretch_s": [fit.t_first_s, fit.t_last_s],
        "bias_calibration": [b0, b1],
        "config_toml": f"[estimator]\nestimate_bias = false\nbias_calibration = [{b0!r}, {b1!r}]",
    }
