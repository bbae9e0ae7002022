"""The frame clock on its own: stamps in, decisions out (``stack/clock.py``)."""

from __future__ import annotations

import math

import pytest

from vehicle_stack.stack.clock import (
    CLOCK_STEP_FRAMES,
    LATE_WINDOW_S,
    MAX_GAP_S,
    MAX_TIMESTAMP,
    Decision,
    FrameClock,
    Step,
    Verdict,
)

T0 = 1.78e9  # an absolute (epoch) log start


def used(clock: FrameClock, stamp: float) -> Decision:
    """A frame that passes its checks: on the clock, which it moves."""
    d = clock.frame(stamp)
    assert d.verdict is Verdict.ON_CLOCK, d
    clock.advance(d.t)
    return d


def running(seconds: float = 10.0, period: float = 0.02) -> FrameClock:
    """A clock fed frames every ``period`` from T0 to T0 + seconds."""
    clock = FrameClock()
    for k in range(round(seconds / period) + 1):
        used(clock, T0 + k * period)
    assert clock.now == pytest.approx(seconds)
    return clock


def test_whole_microseconds_absolute_and_relative_stamps_give_the_same_clock() -> None:
    stamps = [0.0, 0.0100004, 0.0199996, 0.123456, 0.9, 1.000001]
    rel, abs_ = FrameClock(), FrameClock()
    a = [used(rel, s).t for s in stamps]
    b = [used(abs_, T0 + s).t for s in stamps]
    assert a == b  # bit for bit, not approximately
    assert a[1] == pytest.approx(0.01) and a[2] == pytest.approx(0.02)
    assert abs_.t0_us == round(T0 * 1e6) and rel.t0_us == 0
    assert abs_.log_now() == pytest.approx(T0 + 1.000001, abs=1e-6)
    assert FrameClock().log_now() is None


def test_late_frames_within_the_window_are_on_the_clock_and_do_not_move_it_back() -> None:
    clock = running()
    late = clock.frame(T0 + 10.0 - 0.8 * LATE_WINDOW_S)
    assert late.verdict is Verdict.ON_CLOCK and late.t < clock.now
    clock.advance(late.t)
    assert clock.now == pytest.approx(10.0)
    too_late = clock.frame(T0 + 10.0 - 2 * LATE_WINDOW_S)
    assert too_late == Decision(Verdict.BACKWARDS, too_late.t)
    assert clock.now == pytest.approx(10.0) and clock.steps == 0


def test_one_stamp_far_ahead_is_rejected_and_leaves_the_clock_alone() -> None:
    clock = running()
    assert clock.frame(T0 + 10.0 + 1e4).verdict is Verdict.AHEAD
    assert clock.frame(T0 + 10.0 + MAX_GAP_S + 0.01).verdict is Verdict.AHEAD
    assert clock.now == pytest.approx(10.0)
    used(clock, T0 + 10.02)  # the next good frame: on the clock, the count starts over
    assert clock.now == pytest.approx(10.02)
    assert clock.gaps == clock.steps == 0


def test_a_jump_ahead_needs_agreeing_frames_then_the_clock_jumps() -> None:
    clock = running()
    resume = T0 + 18.0  # 8 s of silence
    for k in range(CLOCK_STEP_FRAMES - 1):
        d = clock.frame(resume + 0.02 * k)
        assert d.verdict is Verdict.AHEAD and d.step is Step.NONE
        assert clock.now == pytest.approx(10.0)
    d = clock.frame(resume + 0.02 * (CLOCK_STEP_FRAMES - 1))
    assert d.verdict is Verdict.AHEAD and d.step is Step.JUMP
    assert clock.now == d.t == pytest.approx(8.0 + 0.02 * (CLOCK_STEP_FRAMES - 1) + 10.0)
    assert clock.gaps == clock.steps == 1
    used(clock, resume + 0.02 * CLOCK_STEP_FRAMES)  # and goes on from there


def test_frames_ahead_that_do_not_agree_start_the_count_again() -> None:
    clock = running()
    for k in range(3 * CLOCK_STEP_FRAMES):
        # every frame 2 s further ahead than the previous one: no two agree
        d = clock.frame(T0 + 12.0 + 2 * MAX_GAP_S * k)
        assert d.verdict is Verdict.AHEAD and d.step is Step.NONE
    # agreeing frames, but a good frame in between starts the count again
    for k in range(CLOCK_STEP_FRAMES - 1):
        assert clock.frame(T0 + 20.0 + 0.02 * k).step is Step.NONE
    used(clock, T0 + 10.02)
    for k in range(CLOCK_STEP_FRAMES - 1):
        assert clock.frame(T0 + 20.0 + 0.02 * k).step is Step.NONE
    assert clock.steps == 0 and clock.now == pytest.approx(10.02)


def stepped_back(seconds: float = 5.0) -> tuple[FrameClock, int, float]:
    """A clock at 10 s whose source then stepped back ``seconds`` (NTP, a logger
    restart), confirmed, and went on for 0.2 s: (clock, t0 before the step, stamp of its
    next frame)."""
    clock = running()
    t0_us = clock.t0_us
    assert t0_us is not None
    back = T0 + 10.0 - seconds
    for k in range(CLOCK_STEP_FRAMES - 1):
        d = clock.frame(back + 0.02 * k)
        assert d.verdict is Verdict.BACKWARDS and d.step is Step.NONE
    d = clock.frame(back + 0.02 * (CLOCK_STEP_FRAMES - 1))
    assert d.verdict is Verdict.BACKWARDS and d.step is Step.BACK
    assert clock.steps == 1 and clock.gaps == 0
    assert clock.now == pytest.approx(10.0)  # time went on: the clock did not move back
    # the frames after it continue from the clock: the last rejected one's time is 10 s
    for k in range(CLOCK_STEP_FRAMES, CLOCK_STEP_FRAMES + 10):
        nxt = used(clock, back + 0.02 * k)
        assert nxt.t == pytest.approx(10.0 + 0.02 * (k - CLOCK_STEP_FRAMES + 1))
    assert clock.t0_us == t0_us - round((seconds - 0.02 * (CLOCK_STEP_FRAMES - 1)) * 1e6)
    return clock, t0_us, back + 0.02 * (CLOCK_STEP_FRAMES + 10)


def test_a_step_back_moves_the_time_base_and_a_jump_back_undoes_it() -> None:
    clock, t0_us, stamp = stepped_back(5.0)
    assert clock.now == pytest.approx(10.2)
    # the source comes back to its old time base (+5 s): the step is undone, no gap
    old = stamp + 5.0
    for k in range(CLOCK_STEP_FRAMES - 1):
        d = clock.frame(old + 0.02 * k)
        assert d.verdict is Verdict.AHEAD and d.step is Step.NONE
    d = clock.frame(old + 0.02 * (CLOCK_STEP_FRAMES - 1))
    assert d.verdict is Verdict.AHEAD and d.step is Step.UNDO
    assert clock.steps == 2 and clock.gaps == 0 and clock.now == pytest.approx(10.2)
    # the time base is the old one, less the time of the frames held back at either step
    # (0.38 + 0.4 s: each of their times became the clock's)
    assert clock.t0_us == t0_us + 780_000
    assert used(clock, old + 0.02 * CLOCK_STEP_FRAMES).t == pytest.approx(10.22)


def test_after_a_step_back_a_jump_of_another_size_is_a_gap() -> None:
    clock, _, stamp = stepped_back(5.0)
    ahead = stamp + 5.0 + 2 * MAX_GAP_S  # not the step back undone
    for k in range(CLOCK_STEP_FRAMES - 1):
        assert clock.frame(ahead + 0.02 * k).step is Step.NONE
    d = clock.frame(ahead + 0.02 * (CLOCK_STEP_FRAMES - 1))
    assert d.step is Step.JUMP and clock.gaps == 1 and clock.now == d.t


def test_frames_behind_then_ahead_do_not_add_up_to_a_step() -> None:
    clock = running()
    for k in range(CLOCK_STEP_FRAMES):
        stamp = T0 + (5.0 if k % 2 else 15.0) + 0.02 * k
        assert clock.frame(stamp).step is Step.NONE
    assert clock.steps == 0


@pytest.mark.parametrize(
    "stamp", [math.nan, math.inf, -math.inf, 2 * MAX_TIMESTAMP, -2 * MAX_TIMESTAMP, None, "1.0"]
)
def test_bad_timestamps_are_rejected_and_set_nothing(stamp: object) -> None:
    clock = FrameClock()
    d = clock.frame(stamp)  # type: ignore[arg-type]
    assert d.verdict is Verdict.BAD_TIMESTAMP and math.isnan(d.t) and d.step is Step.NONE
    assert clock.t0_us is None and clock.now == -math.inf
    used(clock, T0)  # the first good stamp is the start
    assert clock.t0_us == round(T0 * 1e6) and clock.now == 0.0
    assert clock.frame(stamp).verdict is Verdict.BAD_TIMESTAMP  # type: ignore[arg-type]
    assert clock.now == 0.0


def test_the_first_frame_sets_the_start_even_if_it_fails_its_checks() -> None:
    clock = FrameClock()
    assert clock.frame(T0 + 3.0) == Decision(Verdict.ON_CLOCK, 0.0)
    assert clock.t0_us == round((T0 + 3.0) * 1e6)
    assert clock.now == -math.inf  # not advanced: any next stamp is on the clock
    assert clock.frame(T0 + 1.0).verdict is Verdict.ON_CLOCK


def test_poll_moves_the_clock_forward_only() -> None:
    clock = FrameClock()
    assert clock.poll(T0) is None  # no frame yet: no time base
    used(clock, T0)
    assert clock.poll(T0 + 0.5) == pytest.approx(0.5) and clock.now == pytest.approx(0.5)
    assert clock.poll(T0 + 0.2) is None and clock.now == pytest.approx(0.5)
    assert clock.log_time(clock.now) == pytest.approx(T0 + 0.5, abs=1e-6)
