"""Seeded sensor and frame faults for the closed-loop simulator (tests/faults/).

A fault acts in a window of plant time [start_s, end_s). Sensor faults change the
readings before they are encoded (the frame is well formed, its value is wrong); frame
faults act on the encoded frames on their way to the stack (lost, repeated, late, with a
stepped clock). Randomness (which frames a spike or a duplicate hits) comes from one
generator seeded by ``seed``, never from the sensors' own generators, so a run with a fault
has the same sensor noise as the run without it.

Kinds and ``magnitude``:

- ``wheel_dropout``: the wheel-speed frames are lost (their counters still advance);
- ``imu_stuck``: the accelerometer repeats its reading from the window's start;
- ``imu_spike``: readings hit with probability ``probability`` get ``magnitude`` m/s^2
  added (10 g saturates the DBC's +-32.8 m/s^2 signal);
- ``imu_bias_step``: ``magnitude`` m/s^2 added to every reading (a shifted mount);
- ``wheel_zero``: wheel ``wheel`` (0 FL, 1 FR, 2 RL, 3 RR) reads 0 (a failed sensor);
- ``wheel_slip``: the front (driven) wheels spin under traction, reading (1 + ``magnitude``)
  times the speed, and lock under braking, (1 - ``magnitude``) times;
- ``clock_step``: every frame's timestamp ``magnitude`` s earlier (the source clock
  stepped back) from the window's start on;
- ``duplicate_frames``: frames hit with ``probability`` are delivered twice;
- ``late_frames``: frames hit with ``probability`` arrive ``magnitude`` s late, after
  frames stamped later (out of order).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass

import can
import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
SENSOR_KINDS = ("imu_stuck", "imu_spike", "imu_bias_step", "wheel_zero", "wheel_slip")
FRAME_KINDS = ("wheel_dropout", "clock_step", "duplicate_frames", "late_frames")
FAULT_KINDS = SENSOR_KINDS + FRAME_KINDS
SOURCES = ("wheel", "imu", "ref")


@dataclass(frozen=True)
class Fault:
    kind: str
    start_s: float
    end_s: float = math.inf
    magnitude: float = 0.0
    probability: float = 1.0
    wheel: int = 0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault {self.kind!r} is not one of {', '.join(FAULT_KINDS)}")
        if not self.start_s < self.end_s:
            raise ValueError("a fault window needs start_s < end_s")
        if not 0.0 <= self.probability <= 1.0 or self.wheel not in range(4):
            raise ValueError("probability must be in [0, 1] and wheel in 0..3")

    def active(self, t: float) -> bool:
        return self.start_s <= t < self.end_s


@dataclass(frozen=True)
class Delivery:
    """A frame on its way to the stack: the sensor it comes from and the frame."""

    source: str
    frame: can.Message


class FaultInjector:
    """Applies the faults; the closed loop calls it for every reading and every step."""

    def __init__(self, faults: Sequence[Fault], seed: int = 0) -> None:
        self.faults = tuple(faults)
        self._rng = np.random.default_rng([seed, 0xFA017])
        self._stuck: dict[int, float] = {}  # fault index -> the value it sticks at
        self._held: list[tuple[float, int, Delivery]] = []  # (release stamp, order, frame)
        self._order = 0
        self.injected: dict[str, int] = {f.kind: 0 for f in self.faults}

    def _hit(self, f: Fault) -> bool:
        return f.probability >= 1.0 or bool(self._rng.random() < f.probability)

    def _count(self, f: Fault) -> None:
        self.injected[f.kind] += 1

    def accel(self, t: float, a: float) -> float:
        """The accelerometer reading at plant time t."""
        for i, f in enumerate(self.faults):
            if not f.active(t):
                continue
            if f.kind == "imu_stuck":
                a = self._stuck.setdefault(i, a)
                self._count(f)
            elif f.kind == "imu_bias_step" or (f.kind == "imu_spike" and self._hit(f)):
                a += f.magnitude
                self._count(f)
        return a

    def wheels(self, t: float, w: Array, force_n: float) -> Array:
        """The four wheel speeds (FL FR RL RR) at plant time t under the applied force."""
        w = np.array(w, dtype=float)
        for f in self.faults:
            if not f.active(t):
                continue
            if f.kind == "wheel_zero":
                w[f.wheel] = 0.0
                self._count(f)
            elif f.kind == "wheel_slip":
                w[:2] *= 1.0 + math.copysign(f.magnitude, force_n)
                self._count(f)
        return w

    def frames(self, t: float, now_stamp: float, step: Sequence[Delivery]) -> list[can.Message]:
        """The frames that reach the stack in the plant step ending at t (frames held back
        earlier first, once their time has come); ``now_stamp`` is that time on the frames'
        clock."""
        out: list[Delivery] = []
        for d in step:
            out.extend(self._frame(t, d))
        due = [h for h in self._held if h[0] <= now_stamp + 1e-9]
        self._held = [h for h in self._held if h[0] > now_stamp + 1e-9]
        return [h[2].frame for h in sorted(due, key=lambda h: h[:2])] + [d.frame for d in out]

    def _frame(self, t: float, d: Delivery) -> list[Delivery]:
        copies = [d]
        for f in self.faults:
            if not f.active(t):
                continue
            if f.kind == "wheel_dropout" and d.source == "wheel":
                self._count(f)
                return []
            if f.kind == "clock_step":
                self._count(f)
                copies = [_restamped(c, c.frame.timestamp - f.magnitude) for c in copies]
            elif f.kind == "duplicate_frames" and self._hit(f):
                self._count(f)
                copies = [c for c in copies for _ in range(2)]
            elif f.kind == "late_frames" and self._hit(f):
                self._count(f)
                for c in copies:
                    self._held.append((c.frame.timestamp + f.magnitude, self._order, c))
                    self._order += 1
                return []
        return [_restamped(c, c.frame.timestamp) if i else c for i, c in enumerate(copies)]


def _restamped(d: Delivery, stamp: float) -> Delivery:
    frame = copy.copy(d.frame)
    frame.timestamp = round(stamp * 1e6) / 1e6
    return Delivery(d.source, frame)
