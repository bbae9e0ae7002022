"""The telemetry topics: one JSON schema per topic, and typed messages to JSON-able dicts.

Key expressions are ``vehicle/<id>/<topic>`` (docs/design.md; the id is the config's
``vehicle_id``, by default the profile's name). Every payload is a JSON object with ``t``
(s, the stack's clock) and ``t_ns`` (the same in whole ns), and, once the stack has seen a
frame, ``t_log_ns``: the same instant in the frames' own time base (the recorder's MCAP
log_time). Non-finite floats become ``null`` (JSON has no NaN). Pure: no Zenoh, no files.

``measurement/reference_position`` (the reference unit, evaluation only) is published
beside the design topics (docs/design.md) so that a report can show the errors from the MCAP alone.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from vehicle_stack.messages import (
    Acceleration,
    Estimate,
    ForceCommand,
    ReferencePosition,
    WheelSpeeds,
)

KEY_ROOT = "vehicle"

_NUM = {"type": ["number", "null"]}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_NUM_LIST = {"type": "array", "items": _NUM}
_OPT_STR = {"type": ["string", "null"]}
# the estimated state with its covariance (row-major 2x2) and sigma_s = sqrt(p_ss)
_STATE = {k: _NUM for k in ("s_m", "v_mps", "p_ss", "p_sv", "p_vv", "sigma_s_m")}
_COUNTS = {"type": "object", "additionalProperties": _INT}
_LATENCY = {
    "type": "object",
    "description": "microseconds over the health period (null: no samples)",
    "properties": {"n": _INT, "p50_us": _NUM, "p99_us": _NUM, "max_us": _NUM},
    "required": ["n", "p50_us", "p99_us", "max_us"],
}


def _schema(title: str, description: str, props: dict[str, Any], required: list[str]) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": {"t": _NUM, "t_ns": _INT, "t_log_ns": _T_LOG_NS, **props},
        "required": ["t", "t_ns", *required],
    }


_T_LOG_NS = {
    "type": "integer",
    "description": "t in the frames' own time base, ns (since the epoch when the log's "
    "stamps are absolute): the MCAP log_time",
}
_INNOVATION = {
    "type": ["object", "null"],
    "properties": {"y": _NUM, "s": _NUM, "nis": _NUM, "accepted": _BOOL},
    "required": ["y", "s", "nis", "accepted"],
}

SCHEMAS: dict[str, dict[str, Any]] = {
    "measurement/wheel_speed": _schema(
        "vehicle_stack.WheelSpeeds",
        "Four wheel speeds (m/s) and their mean v_m",
        {"fl": _NUM, "fr": _NUM, "rl": _NUM, "rr": _NUM, "v_m": _NUM},
        ["fl", "fr", "rl", "rr", "v_m"],
    ),
    "measurement/imu": _schema(
        "vehicle_stack.Acceleration",
        "Longitudinal accelerometer a_sensor = a + g sin(theta), m/s^2",
        {"a_sensor": _NUM},
        ["a_sensor"],
    ),
    "measurement/reference_position": _schema(
        "vehicle_stack.ReferencePosition",
        "Reference unit (evaluation only, never fed to the estimator)",
        {"s_m": _NUM, "v_mps": _NUM, "valid": _BOOL},
        ["s_m", "v_mps", "valid"],
    ),
    "estimate": _schema(
        "vehicle_stack.Estimate",
        "Estimated [s, v], covariance, mode, dead reckoning beside it, last innovations",
        {
            **_STATE,
            "mode": _STR,
            "s_dead_reckoning_m": _NUM,
            "innovations": {
                "type": "object",
                "properties": {"speed": _INNOVATION, "theta": _INNOVATION},
            },
            "last_fix_shift_m": _NUM,
        },
        ["s_m", "v_mps", "p_ss", "mode"],
    ),
    "reference": _schema(
        "vehicle_stack.Reference",
        "The planner's reference at the estimated position and over the MPC horizon",
        {
            "s_m": _NUM,
            "v_ref_mps": _NUM,
            "grade": _NUM,
            "v_min_mps": _NUM,
            "v_max_mps": _NUM,
            "horizon": {
                "type": "object",
                "properties": {
                    "v_ref_mps": _NUM_LIST,
                    "grade": _NUM_LIST,
                    "v_min_mps": _NUM_LIST,
                    "v_max_mps": _NUM_LIST,
                },
            },
        },
        ["s_m", "v_ref_mps", "grade", "v_min_mps", "v_max_mps"],
    ),
    "command": _schema(
        "vehicle_stack.ForceCommand",
        "Force command u = F_traction - F_brake (N) as sent, with the MPC's request and stats",
        {
            "force_n": _NUM,
            "mode": _STR,
            "v_mps": _NUM,
            "v_ref_mps": _NUM,
            "requested_n": _NUM,
            "solve_us": _NUM,
            "solver_status": _STR,
            "force_min_n": _NUM,
            "force_max_n": _NUM,
        },
        ["force_n", "mode", "requested_n", "solve_us", "solver_status"],
    ),
    "health": _schema(
        "vehicle_stack.Health",
        "Stack health at the status rate (1 Hz): counts since the start; rates, latency and "
        "solve-time percentiles over the period since the previous health message",
        {
            "state": _STR,
            "estimator_mode": _STR,
            "frames": _INT,
            "frames_used": _INT,
            "frames_rejected": _COUNTS,
            "input_rate_hz": {"type": "object", "additionalProperties": _NUM},
            "counter_gaps": _COUNTS,
            "estimate": {"type": "object", "properties": _STATE, "required": list(_STATE)},
            "command_mode": _OPT_STR,
            "solver_status": _OPT_STR,
            "solver_failures": _INT,
            "solve": _LATENCY,
            "compute_latency": _LATENCY,
            "loop_latency": _LATENCY,
            "bus": {
                "type": ["object", "null"],
                "description": "live only (null in replay)",
                "properties": {
                    "state": {"enum": ["ok", "error", "down"]},
                    "link_up": {"type": ["boolean", "null"]},
                    "errors": _COUNTS,
                    "down_events": _INT,
                    "down_s": _NUM,
                    "suppressed_frames": _INT,
                    "sent": _INT,
                    "received": _INT,
                },
                "required": ["state", "errors", "down_events", "suppressed_frames"],
            },
            "timestamp_gaps": _INT,
            "telemetry_dropped": _INT,
            "faults": {
                "type": "array",
                "items": _STR,
                "description": "input faults active now (monitor.FAULT_BITS; FAULT_FLAGS bits)",
            },
            "fault_events": _COUNTS,
            "clock_steps": _INT,
        },
        [
            "state",
            "estimator_mode",
            "frames",
            "frames_used",
            "frames_rejected",
            "input_rate_hz",
            "estimate",
            "solve",
            "loop_latency",
            "bus",
        ],
    ),
}

TOPICS = tuple(SCHEMAS)

# Typed message class -> topic, for messages published as they are.
MESSAGE_TOPICS: dict[type, str] = {
    WheelSpeeds: "measurement/wheel_speed",
    Acceleration: "measurement/imu",
    ReferencePosition: "measurement/reference_position",
    Estimate: "estimate",
    ForceCommand: "command",
}


def key_expr(vehicle_id: str, topic: str, root: str = KEY_ROOT) -> str:
    return f"{root}/{vehicle_id}/{topic}"


def topic_of(key: str) -> str:
    """``vehicle/<id>/<topic>`` -> ``<topic>``."""
    parts = key.split("/", 2)
    return parts[2] if len(parts) == 3 else key


_FIELDS: dict[type, tuple[str, ...]] = {}


def _fields(cls: type) -> tuple[str, ...]:
    names = _FIELDS.get(cls)
    if names is None:
        names = _FIELDS[cls] = tuple(f.name for f in dataclasses.fields(cls))
    return names


def _json_value(value: Any) -> Any:
    if type(value) is float:  # the common case first
        return value if math.isfinite(value) else None
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.ndarray):
        return [_json_value(x) for x in value.tolist()]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {name: _json_value(getattr(value, name)) for name in _fields(type(value))}
    if isinstance(value, Mapping):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_value(x) for x in value]
    raise TypeError(f"not JSON-able: {type(value).__name__}")


def to_payload(msg: Any, time_base_us: int | None = None) -> dict[str, Any]:
    """A typed message of messages.py (or a mapping of fields, dataclasses inside merged
    in under ``"message"``) as a JSON-able dict with ``t`` and ``t_ns``; with the frames'
    time base (``FrameClock.t0_us``) also ``t_log_ns``, the time in the frames' own time
    base (ns since the epoch when the log's stamps are absolute): the MCAP log_time."""
    if isinstance(msg, Mapping):
        out: dict[str, Any] = {}
        inner = msg.get("message")
        if inner is not None:
            out.update(_json_value(inner))
        out.update({k: _json_value(v) for k, v in msg.items() if k != "message"})
    else:
        out = _json_value(msg)
        if not isinstance(out, dict):
            raise TypeError(f"not a message: {type(msg).__name__}")
    if isinstance(msg, WheelSpeeds):
        out["v_m"] = _json_value(msg.v_m)
    t = out.get("t")
    if not isinstance(t, float | int):
        raise ValueError("a message needs a finite time t")
    out["t_ns"] = round(t * 1e9)
    if time_base_us is not None:
        out["t_log_ns"] = (time_base_us + round(t * 1e6)) * 1000
    return out
