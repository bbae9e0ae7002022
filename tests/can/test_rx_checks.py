"""The rx checks: counter repeat rejected, gaps and lost frames counted, input age."""

from __future__ import annotations

import pytest

from tests.can.test_codec import rx_for
from vehicle_stack.can.codec import Codec, Rejected
from vehicle_stack.can.rx_checks import RxChecks


def test_counter_repeat_is_rejected_and_gaps_are_counted(codec: Codec) -> None:
    rx = rx_for(codec, "VS_WHEEL_SPEEDS")
    imu = rx_for(codec, "VS_IMU")
    checks = RxChecks()
    checks.check_counter(rx, {"COUNTER": 14})
    checks.check_counter(rx, {"COUNTER": 15})
    checks.check_counter(rx, {"COUNTER": 0})  # roll-over is no gap
    assert checks.counter_gaps == {}
    with pytest.raises(Rejected) as exc:
        checks.check_counter(rx, {"COUNTER": 0})
    assert exc.value.reason == "counter_repeat"
    checks.check_counter(rx, {"COUNTER": 1})  # the repeat did not move the counter on
    assert checks.counter_gaps == {}
    checks.check_counter(rx, {"COUNTER": 3})  # one frame lost, this one accepted
    assert checks.counter_gaps == {"VS_WHEEL_SPEEDS": 1}
    assert checks.lost_frames == {"VS_WHEEL_SPEEDS": 1}
    checks.check_counter(rx, {"COUNTER": 1})  # 3 -> 1 across the wrap: 13 lost
    assert checks.counter_gaps == {"VS_WHEEL_SPEEDS": 2}
    assert checks.lost_frames == {"VS_WHEEL_SPEEDS": 14}
    checks.check_counter(rx, {"COUNTER": 2})
    # the counters of other messages are independent
    checks.check_counter(imu, {"COUNTER": 2})
    checks.check_counter(imu, {"COUNTER": 3})
    assert checks.counter_gaps == {"VS_WHEEL_SPEEDS": 2}


def test_rx_checks_age(codec: Codec) -> None:
    rx = rx_for(codec, "VS_IMU")
    checks = RxChecks()
    assert checks.age("VS_IMU", 5.0) == float("inf")
    checks.received(rx, 2.0)
    assert checks.age("VS_IMU", 5.0) == pytest.approx(3.0)
