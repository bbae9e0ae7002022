"""What a run ran, what it did not and why: one line each, for stderr and the replay JSON.

Estimation runs from the first wheel speed on; control only with a route and the
profile's command message. ``before_run`` gives the lines known from the inputs alone (a
live run prints them at its start), ``after_run`` those of a finished run (the replay's
``ran`` block): what the log did not carry, and a warning when most frames are ids the
profile does not read.
"""

from __future__ import annotations

from typing import Any

from vehicle_stack.estimation.map_matching import GROW_AUTO
from vehicle_stack.stack.build import grade_unresolved
from vehicle_stack.stack.pipeline import Pipeline

UNKNOWN_SHARE = 0.5  # warn when more than this share of the frames are unknown_id


def before_run(pipeline: Pipeline) -> list[str]:
    """What will not run, from the inputs alone."""
    profile = pipeline.codec.profile
    lines = []
    if profile.command is None:
        lines.append(f"localization only: profile {profile.name} has no command message")
    elif pipeline.references is None:
        lines.append("no route: no control")
    est = pipeline.estimator
    if est.grade_map is None and pipeline.config.estimator.kind != "dead_reckoning":
        kind = pipeline.config.estimator.kind
        lines.append(f"no grade map: dead reckoning only (the {kind} estimator needs --map)")
    elif est.map_aided and pipeline.config.estimator.grade_fixes == "off":
        lines.append(_grade_off_line(pipeline))
    return lines


def _grade_off_line(pipeline: Pipeline) -> str:
    """Why the map's grade is not used: the profile's wheel speed, or the config."""
    codec = pipeline.codec
    why = grade_unresolved(codec)
    if not why:
        return 'grade map not used: estimator.grade_fixes = "off"; velocity integration'
    limits = codec.input_limits()
    rate, step = limits.wheel_speed_rate_hz, limits.wheel_speed_step_mps
    rate_text = "an unknown rate" if rate is None else f"{rate:g} Hz"
    return (
        f"grade map not used: wheel speed {codec.profile.wheel_speeds.message} at "
        f"{rate_text} in {step:.2f} m/s steps does not resolve the grade "
        f"({', '.join(why)}); velocity integration with its sigma "
        '(estimator.grade_fixes = "on" uses it anyway)'
    )


def _never_used(pipeline: Pipeline, what: str, message: str) -> str | None:
    if pipeline.health_windows.used_by_message[message] > 0:
        return None
    frame_id = pipeline.codec.messages[message].frame_id
    name = f"message {message} (0x{frame_id:X})"
    rejected = pipeline.rejected_by_message[message]
    if rejected:
        return f"no {what}: all {rejected:,} frames of {name} rejected (frames_rejected)"
    return f"no {what}: {name} never seen in the log"


def _growing_line(pipeline: Pipeline) -> str | None:
    """The matcher's window grew from the reference's first fix (``grow = "auto"``,
    resolved on there; the estimator's matcher may have handed over to the sliding window
    since, so its config says it, not its state)."""
    est, reference = pipeline.estimator, pipeline.reference
    auto = pipeline.config.estimator.matching.grow == GROW_AUTO
    grew = est.matcher is not None and est.config.matching.grow is True
    if not auto or not grew or reference is None:
        return None
    assert reference.start is not None  # the estimator was restarted there
    return (
        f"window grows from the reference's first fix (s = {reference.start[1]:.1f} m, "
        'the GPS lost there): estimator.matching.grow = "auto"'
    )


def after_run(pipeline: Pipeline) -> list[str]:
    """What did not run on this log and why, then the warnings."""
    profile = pipeline.codec.profile
    lines = before_run(pipeline)
    missing = [
        line
        for what, message in (
            ("wheel speeds", profile.wheel_speeds.message),
            ("acceleration", profile.acceleration.message),
        )
        if (line := _never_used(pipeline, what, message)) is not None
    ]
    lines += missing
    if (line := _growing_line(pipeline)) is not None:
        lines.append(line)
    unknown = pipeline.rejected["unknown_id"]
    if pipeline.frames and unknown > UNKNOWN_SHARE * pipeline.frames:
        # a car's bus carries many messages a profile does not read; with its inputs
        # missing too, the profile may be the wrong one
        hint = (
            ": is it the car's profile? (--profile auto picks one by fingerprint)"
            if missing
            else ""
        )
        lines.append(
            f"warning: {unknown:,} of {pipeline.frames:,} frames "
            f"({100 * unknown / pipeline.frames:.0f} %) have ids profile {profile.name} does "
            f"not read (unknown_id){hint}"
        )
    return lines


def ran_block(pipeline: Pipeline, first: list[str]) -> dict[str, Any]:
    """The replay JSON's ``ran``: what ran (estimation, control), one summary line, and
    the lines of what did not and why (``first``: lines before them, e.g. the profile's
    pick)."""
    wheel = pipeline.codec.profile.wheel_speeds.message
    estimation = pipeline.health_windows.used_by_message[wheel] > 0
    map_aided = estimation and pipeline.estimator.map_aided
    control = pipeline.control.n_commands > 0
    parts = []
    if estimation:
        how = pipeline.config.estimator.kind if map_aided else "dead reckoning"
        parts.append(f"estimation ({how})")
    if control:
        parts.append(f"control ({pipeline.control.n_commands:,} commands)")
    summary = "ran: " + (" and ".join(parts) if parts else "nothing")
    if not (estimation and control):
        missing = [n for n, ok in (("estimation", estimation), ("control", control)) if not ok]
        summary += "; not " + " nor ".join(missing)
    return {
        "estimation": estimation,
        "map_aided": map_aided,
        "control": control,
        "summary": summary,
        "lines": [*first, *after_run(pipeline)],
    }
