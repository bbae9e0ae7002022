"""Rx checks that need history: rolling counters and message timeouts."""

from __future__ import annotations

from collections import Counter

from vehicle_stack.can.codec import Rejected, RxMessage


class RxChecks:
    """Per-message counter and timeout state.

    A repeated counter value is a duplicated (or stuck) frame and is rejected; a gap means
    frames were lost before this one, which is counted but does not spoil this frame.
    """

    def __init__(self) -> None:
        self._last_counter: dict[str, int] = {}
        self._last_rx: dict[str, float] = {}
        self.counter_gaps: Counter[str] = Counter()
        self.lost_frames: Counter[str] = Counter()

    def check_counter(self, rx: RxMessage, values: dict[str, float]) -> None:
        if rx.counter is None:
            return
        value = rx.counter.value(values)
        last = self._last_counter.get(rx.name)
        if last is not None:
            step = (value - last) % rx.counter.modulo
            if step == 0:
                raise Rejected("counter_repeat")
            if step != 1:
                self.counter_gaps[rx.name] += 1
                self.lost_frames[rx.name] += step - 1
        self._last_counter[rx.name] = value

    def received(self, rx: RxMessage, t: float) -> None:
        self._last_rx[rx.name] = t

    def age(self, name: str, t: float) -> float:
        """Seconds since the message was last accepted (inf if never)."""
        last = self._last_rx.get(name)
        return float("inf") if last is None else t - last
