"""The stack's clock: frame timestamps to seconds since the first frame, and whether a
frame is on that clock.

A frame's own timestamp is the clock (kernel rx time live, log time in replay), via whole
microseconds so that every log format (absolute or relative stamps) gives the same clock.
``FrameClock.frame`` tells for each timestamp whether the frame is on the clock, or why
not, and whether it confirmed a step of the source clock; the caller moves the clock
(``advance``) only with a frame that passed its checks, so that one bogus stamp (or a few
re-sent old frames) cannot move it.

Pure: timestamps in (seconds in the frames' own time base), decisions out; no frames, no
wall clock.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

LATE_WINDOW_S = 0.05  # frames older than the clock by more than this are rejected
MAX_GAP_S = 1.0  # a timestamp jump past this is counted as a gap
MAX_TIMESTAMP = 1e11  # s: beyond the year 5000 a timestamp is garbage
# this many frames in a row behind the clock are no late frames: the source clock stepped
# (NTP, a logger restart, one bogus stamp far ahead): the clock goes on from there
CLOCK_STEP_FRAMES = 20


def valid_timestamp(ts: object) -> bool:
    """A number of seconds within MAX_TIMESTAMP of zero (NaN and infinities are not)."""
    return isinstance(ts, float | int) and abs(ts) <= MAX_TIMESTAMP


class Verdict(enum.Enum):
    """A frame on the clock, or the reason it is rejected (the ``frames_rejected`` key)."""

    ON_CLOCK = "on_clock"
    BAD_TIMESTAMP = "bad_timestamp"
    AHEAD = "timestamp_ahead"
    BACKWARDS = "timestamp_backwards"


class Step(enum.Enum):
    """A step of the source clock, confirmed by CLOCK_STEP_FRAMES frames off the clock."""

    NONE = "none"
    BACK = "back"  # the time base moved so that those frames continue from the clock
    UNDO = "undo"  # a jump ahead undid the last step back: the old time base is back
    JUMP = "jump"  # the clock jumped ahead to the frame (a gap)


@dataclass(frozen=True, slots=True)
class Decision:
    verdict: Verdict
    t: float = math.nan  # the frame's time, s since the first frame (NaN: bad timestamp)
    step: Step = Step.NONE


class FrameClock:
    """Seconds since the first frame (``now``: -inf before it) and the frames off it."""

    def __init__(self) -> None:
        self.t0_us: int | None = None  # the first frame's stamp in the current time base
        self.now = -math.inf
        self.steps = 0  # confirmed steps of the source clock
        self.gaps = 0  # of them, jumps ahead
        # frames in a row off the clock: (offset of the last, ahead?, count)
        self._off: tuple[float, bool, int] | None = None
        self._last_back_us: int | None = None  # the last step back of the time base

    def seconds(self, timestamp: float) -> float:
        """The stamp in seconds since the first frame (the first call sets that frame)."""
        us = round(timestamp * 1e6)
        if self.t0_us is None:
            self.t0_us = us
        return (us - self.t0_us) * 1e-6

    def log_time(self, t: float) -> float:
        """A clock time in the frames' own time base (the stamp of an output frame)."""
        return ((self.t0_us or 0) + round(t * 1e6)) * 1e-6

    def log_now(self) -> float | None:
        """The clock in the frames' own time base (None before the first used frame)."""
        return self.log_time(self.now) if self.now > -math.inf else None

    def frame(self, timestamp: float) -> Decision:
        """Where a received frame's stamp stands against the clock (which it leaves alone
        unless it confirms a jump ahead)."""
        if not valid_timestamp(timestamp):
            return Decision(Verdict.BAD_TIMESTAMP)
        t = self.seconds(float(timestamp))
        if self.now > -math.inf and not (self.now - LATE_WINDOW_S <= t <= self.now + MAX_GAP_S):
            return self._off_clock(t)
        self._off = None
        return Decision(Verdict.ON_CLOCK, t)

    def advance(self, t: float) -> None:
        """A frame at t passed its checks: the clock moves to it (never back)."""
        self.now = max(self.now, t)

    def poll(self, timestamp: float) -> float | None:
        """The clock moved on to ``timestamp`` with no frame (live, a silent bus): its time
        when that is ahead of the clock, else None (also before the first frame)."""
        if self.t0_us is None:
            return None
        t = self.seconds(timestamp)
        if t <= self.now:
            return None
        self.now = t
        return t

    def _off_clock(self, t: float) -> Decision:
        """A frame older than the clock (beyond LATE_WINDOW_S) or a jump ahead of it
        (beyond MAX_GAP_S): rejected. CLOCK_STEP_FRAMES such frames in a row, at offsets
        within MAX_GAP_S of each other, are a step of the source clock:
        - behind: it stepped back (NTP, a logger restart): the time base is moved so that
          those frames continue from the clock (time did go on);
        - ahead: the source was silent (a logger paused) or its clock stepped forward: the
          clock jumps there (a gap, counted; the estimator bridges it with its
          uncertainty growing), unless the jump undoes the last step back (then the old
          time base is restored, no gap)."""
        ahead = t > self.now
        verdict = Verdict.AHEAD if ahead else Verdict.BACKWARDS
        offset = t - self.now
        if self._off is None or abs(offset - self._off[0]) > MAX_GAP_S or self._off[1] != ahead:
            self._off = (offset, ahead, 1)
            return Decision(verdict, t)
        n = self._off[2] + 1
        self._off = (offset, ahead, n)
        if n < CLOCK_STEP_FRAMES:
            return Decision(verdict, t)
        self._off = None
        self.steps += 1
        assert self.t0_us is not None
        shift = round(offset * 1e6)  # this frame's time becomes the clock
        if not ahead:
            self.t0_us += shift
            self._last_back_us = shift
            return Decision(verdict, t, Step.BACK)
        if self._last_back_us is not None and abs(shift + self._last_back_us) <= MAX_GAP_S * 1e6:
            self.t0_us += shift  # the old time base is back: undo that step
            self._last_back_us = None
            return Decision(verdict, t, Step.UNDO)
        self.gaps += 1
        self.now = t
        return Decision(verdict, t, Step.JUMP)


@dataclass
class Ticker:
    """A period on the stack's clock: the control tick, the estimate topic, the status.

    ``due(t)`` is True at the first t it is asked about and then once a period; a tick
    found late (a gap in the frames) is taken at t and the next one is a period after t,
    so a gap never gives a burst of late ticks."""

    period_s: float
    next_t: float | None = None

    def due(self, t: float) -> bool:
        if self.next_t is None:
            self.next_t = t
        if t < self.next_t:
            return False
        self.next_t += self.period_s
        if self.next_t <= t:  # fell behind: resynchronize
            self.next_t = t + self.period_s
        return True
