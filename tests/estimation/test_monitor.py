"""The input-health monitor on its own (pure), and no false alarm on real car logs."""

from __future__ import annotations

from pathlib import Path

import pytest

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.estimation.monitor import FAULT_BITS, InputMonitor, MonitorConfig
from vehicle_stack.io.logs import read_log
from vehicle_stack.stack.pipeline import Pipeline

LOGS = Path(__file__).resolve().parents[3] / "shared" / "data" / "canlogs-eldominio"


def moving(mon: InputMonitor, t: float, v: float = 10.0) -> float:
    return mon.wheels(t, v, v, v, v, True)


def test_healthy_inputs_name_nothing_and_pass_through_bit_for_bit() -> None:
    mon = InputMonitor()
    for k in range(500):
        t = 0.01 * k
        assert mon.accel(t, 0.1 + 0.001 * (k % 7))
        if k % 2 == 0:
            w = (10.0 + 0.01 * (k % 3), 10.02, 9.98, 10.01)
            assert mon.wheels(t, *w, True) == 0.25 * (w[0] + w[1] + w[2] + w[3])
    assert mon.active(5.0) == [] and mon.flags(5.0) == 0 and mon.events == {}


def test_stale_inputs_after_stale_s() -> None:
    mon = InputMonitor()
    mon.frame_time(0.0, 0.0)
    moving(mon, 0.0)
    mon.accel(0.0, 0.0)
    assert mon.active(0.2) == []
    assert mon.active(0.21) == ["wheel_speed_stale", "imu_stale"]
    assert mon.flags(0.21) == 0b11


def test_stuck_imu_only_while_moving() -> None:
    parked, driving = InputMonitor(), InputMonitor()
    for k in range(200):
        t = 0.01 * k
        if k % 2 == 0:
            parked.wheels(t, 0.0, 0.0, 0.0, 0.0, True)
            moving(driving, t)
        parked.accel(t, 0.05)
        driving.accel(t, 0.05)
    assert parked.events == {}  # a parked car's accelerometer may read one value
    assert driving.gated["imu_stuck"] == 200 - 50  # from 0.5 s on
    assert "imu_stuck" in driving.active(2.0)


def test_spike_is_gated_and_the_fault_held_then_cleared() -> None:
    cfg = MonitorConfig()
    mon = InputMonitor(cfg)
    for k in range(10):
        assert mon.accel(0.01 * k, 0.2 + 0.001 * k)
    assert not mon.accel(0.10, 32.767)  # saturated 10 g
    assert not mon.accel(0.11, 5.5)  # 5.3 m/s^2 off the median
    assert mon.accel(0.12, 0.25)
    assert mon.gated["imu_spike"] == 2
    assert "imu_spike" in mon.active(0.11 + cfg.hold_s)
    assert "imu_spike" not in mon.active(0.12 + cfg.hold_s)


def test_bias_from_the_residual_window() -> None:
    cfg = MonitorConfig()
    mon = InputMonitor(cfg)
    for k in range(200):  # 4 s at 50 Hz
        mon.inclination_residual(0.02 * k, 0.3)
    assert mon.events == {}  # 0.3 m/s^2: within what a map's grade error makes
    for k in range(200, 400):
        mon.inclination_residual(0.02 * k, 1.0)
    assert mon.events["imu_bias"] > 0


@pytest.mark.parametrize(
    ("w", "traction", "name", "v"),
    [
        ((10.0, 0.0, 10.0, 10.0), True, "wheel_failed", 10.0),
        ((10.0, 14.0, 10.0, 10.0), True, "wheel_disagreement", 10.0),
        ((13.0, 13.0, 10.0, 10.0), True, "wheel_slip", 10.0),  # spin: the slower axle
        ((7.0, 7.0, 10.0, 10.0), False, "wheel_slip", 10.0),  # lock: the faster axle
    ],
    ids=["zero", "one-off", "spin", "lock"],
)
def test_wheel_checks(w: tuple, traction: bool, name: str, v: float) -> None:
    mon = InputMonitor()
    assert mon.wheels(0.0, *w, traction) == pytest.approx(v)
    assert mon.gated == {name: 1} and mon.flags(0.0) & (1 << FAULT_BITS[name])


def test_fault_bits_fit_the_status_frame() -> None:
    codec = Codec(load_profile("vehicle_stack"))
    sig = next(s for s in codec.messages["VS_STATUS"].signals if s.name == "FAULT_FLAGS")
    assert max(FAULT_BITS.values()) < sig.length
    assert len(set(FAULT_BITS.values())) == len(FAULT_BITS)


@pytest.mark.skipif(not LOGS.is_dir(), reason=f"real CAN logs not found at {LOGS}")
@pytest.mark.parametrize("log", ["turnonlog.log", "runlog.trc"])
def test_no_false_alarm_on_the_real_kona_logs(log: str) -> None:
    """The parked Kona's accelerometer reads one value for seconds: not a stuck IMU."""
    pipeline = Pipeline(Config(), Codec(load_profile("hyundai_kona")), None, None)
    for frame in read_log(LOGS / "kona" / log):
        pipeline.process(frame)
    assert pipeline.used > 500
    assert pipeline.monitor.events == {}
