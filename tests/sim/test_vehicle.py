"""The vehicle on a bus (``sim/vehicle.py``), in one process on a virtual bus with a test
"stack": it stands until the first valid command, sends the closed loop's sensor frames,
applies a valid force, counts and ignores a command with a bad checksum or a repeated
rolling counter, and stops once past the end of its stretch."""

from __future__ import annotations

import threading
import time

import can
import pytest

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.errors import InputError
from vehicle_stack.sim.closed_loop import closed_loop_scenario
from vehicle_stack.sim.vehicle import VehicleRun, drive_on_bus


def test_the_vehicle_answers_valid_commands_and_counts_bad_ones() -> None:
    scenario = closed_loop_scenario("flat", 0)
    codec = Codec(load_profile("vehicle_stack"))
    cmd = "VS_FORCE_CMD"
    car_bus = can.Bus(interface="virtual", channel="vs-vehicle", rx_queue_size=0)
    stack = can.Bus(interface="virtual", channel="vs-vehicle", rx_queue_size=0)
    result: list[VehicleRun] = []
    s0 = float(scenario.route.s_m[0]) if scenario.route is not None else 0.0
    worker = threading.Thread(
        target=lambda: result.append(
            drive_on_bus(scenario, car_bus, s_to=s0 + 3.0, max_duration_s=30.0)
        )
    )
    worker.start()
    try:
        time.sleep(0.5)  # no command yet: the car stands, the sensors report it
        standing = []
        while (m := stack.recv(timeout=0.0)) is not None:
            standing.append(m)
        ids = {m.arbitration_id for m in standing}
        assert ids == {0x100, 0x110, 0x120}  # wheel speeds, IMU, reference unit
        ref = [m for m in standing if m.arbitration_id == 0x120]
        assert codec.decode(codec.checks_of("VS_REF_POSITION"), ref[-1].data)["REF_SPEED"] == 0

        def command(force: float, counter: int) -> can.Message:
            return codec.frame(cmd, {"FORCE_CMD": force, "MODE": 1, "V_REF": 5.0}, counter, 0.0)

        stack.send(command(2000.0, 0))
        bad = command(2000.0, 1)
        bad.data[7] ^= 0xFF  # the checksum byte
        stack.send(bad)
        stack.send(command(2000.0, 1))
        stack.send(command(2000.0, 1))  # the counter repeated: a stale frame
        worker.join(timeout=30.0)
    finally:
        car_bus.shutdown()
        stack.shutdown()
    assert not worker.is_alive()
    run = result[0]
    assert run.reached_end and run.s_m >= s0 + 3.0
    assert run.command_frames == 4 and run.commands == 2
    assert run.commands_rejected["counter_repeat"] == 1 and sum(run.commands_rejected.values()) == 2
    assert run.modes == {"TRACKING": 2} and run.forces == [2000.0, 2000.0]
    assert run.energy_kwh > 0 and run.driven_s > 0


def test_a_stretch_outside_the_route_is_bad_input() -> None:
    scenario = closed_loop_scenario("flat", 0)
    bus = can.Bus(interface="virtual", channel="vs-vehicle-bad")
    try:
        with pytest.raises(InputError, match="--from-s"):
            drive_on_bus(scenario, bus, s_from=10.0, s_to=5.0)
    finally:
        bus.shutdown()
