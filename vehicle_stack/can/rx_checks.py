"""Rx checks that need history: rolling counters and message timeouts."""

from __future__ import annotations

from collections import Counter

from vehicle_stack.can.codec import Rejected, RxMessage


class RxChecks:
    """Per-message counter and timeout state.

    A repeated counter value is a duplicated (or stuck) frame and is rejected; a gap means
    frames were lost before this one, which is counted but does not spoil this frame.
    ``check_counter_value`` is the check; the receivers that ``can/frame_reader.py``
    generates for ``Codec.receive`` do the same on ``last_counter`` in line, and call
    ``counter_gap`` (tests/can/test_frame_reader.py compares the two).
    """

    def __init__(self) -> None:
        self.last_counter: dict[str, int] = {}  # message -> its last accepted counter
        self._last_rx: dict[str, float] = {}
        self.counter_gaps: Counter[str] = Counter()
        self.lost_frames: Counter[str] = Counter()

    def check_counter(self, rx: RxMessage, values: dict[str, float]) -> None:
        """The counter check of a frame's decoded values."""
        if rx.counter is not None:
            self.check_counter_value(rx, rx.counter.value(values))

    def check_counter_value(self, rx: RxMessage, value: int | None) -> None:
        """The counter check of the counter field's value, as ``rx.read`` gives it (None:
        the message has no counter)."""
        counter = rx.counter
        if value is None or counter is None:
            return
        last = self.last_counter.get(rx.name)
        if last is not None:
            step = (value - last) % counter.modulo
            if step == 0:
                raise Rejected("counter_repeat", rx.name)
            if step != 1:
                self.counter_gap(rx.name, step)
        self.last_counter[rx.name] = value

    def counter_gap(self, name: str, step: int) -> None:
        """The counter moved on by ``step`` > 1: step - 1 frames were lost before this one."""
        self.counter_gaps[name] += 1
        self.lost_frames[name] += step - 1

    def received(self, rx: RxMessage, t: float) -> None:
        self._last_rx[rx.name] = t

    def age(self, name: str, t: float) -> float:
        """Seconds since the message was last accepted (inf if never)."""
        last = self._last_rx.get(name)
        return float("inf") if last is None else t - last
