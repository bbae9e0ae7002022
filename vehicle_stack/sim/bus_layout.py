"""How the simulated sensors appear on the stack's bus, for the open-loop log (sim/run.py)
and the closed loop (sim/closed_loop.py): the DBC message and signals of each sensor, the
latency of its frames' timestamps after the sample, and the order of frames that share a
timestamp (wheel speeds, then IMU, then the reference position unit)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class Stream:
    message: str  # DBC message name
    latency_s: float  # frame timestamp after the end of the sampled plant step
    order: int  # among frames of one timestamp, lower first


WHEELS = Stream("VS_WHEEL_SPEEDS", 0.003, 0)
IMU = Stream("VS_IMU", 0.001, 1)
REFERENCE = Stream("VS_REF_POSITION", 0.005, 2)

WHEEL_SIGNALS = ("WHEEL_SPEED_FL", "WHEEL_SPEED_FR", "WHEEL_SPEED_RL", "WHEEL_SPEED_RR")
ACCEL_VERT_MPS2 = 9.81  # the vertical accelerometer reads a level car's gravity


def imu_signals(a_sensor: float) -> dict[str, float]:
    """The IMU frame's values: the longitudinal reading a_sensor (m/s^2)."""
    return {"ACCEL_LONG": a_sensor, "ACCEL_VERT": ACCEL_VERT_MPS2}


def wheel_signals(speeds: Iterable[float]) -> dict[str, float]:
    """The wheel-speed frame's values: FL, FR, RL, RR (m/s)."""
    return dict(zip(WHEEL_SIGNALS, speeds, strict=True))


def reference_signals(s_m: float, v_mps: float) -> dict[str, float]:
    """The reference position unit's frame: true distance and speed, valid."""
    return {"REF_DISTANCE": s_m, "REF_SPEED": v_mps, "REF_VALID": 1}


def in_bus_order(frames: list[tuple[float, int, T]]) -> list[T]:
    """The payloads of (timestamp, stream order, payload) in the order they go on the bus."""
    return [f[2] for f in sorted(frames, key=lambda f: (f[0], f[1]))]
