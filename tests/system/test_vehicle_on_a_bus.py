"""``vehicle`` in one process and ``run`` in another, a closed loop over the Zenoh plugin
bus, on a stretch of the bundled route: driven to the end of the stretch, every command
frame decoded valid (checksum, rolling counter), energy finite and positive. The energy
against ``simulate --closed-loop``'s loop (``run_closed_loop``) on the same stretch and
inputs is printed (``pytest -s``), not bounded: a loaded host falls behind real time."""

from __future__ import annotations

import json
import math
import signal
from dataclasses import replace
from pathlib import Path

import pytest

from tests.processes import STACK, child_env, free_tcp_endpoint, start_child, wait_for_line
from vehicle_stack.config import load_config
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.route_files import load_plan, load_route
from vehicle_stack.sim.closed_loop import closed_loop_scenario, run_closed_loop

STRETCH_M = 250.0


@pytest.mark.slow
def test_vehicle_and_run_close_the_loop_over_the_zenoh_bus(tmp_path: Path) -> None:
    ep, channel = free_tcp_endpoint(), "t-closed-loop"
    stem = tmp_path / "veh"
    env = child_env()
    vehicle = start_child(
        [
            *STACK,
            "vehicle",
            "--scenario",
            "urban-12km",
            "--to-s",
            str(STRETCH_M),
            "--max-duration-s",
            "180",
            "--stack-inputs",
            str(stem),
            "-i",
            "zenoh",
            "-c",
            channel,
            "--bus-kwargs",
            f"listen={ep}",
            "wait_s=0",
            "--json",
        ],
        env,
    )
    run = None
    try:
        wait_for_line(vehicle.stderr, "standing at", "vehicle")
        config = Path(f"{stem}.toml")
        config.write_text(config.read_text() + "\n[telemetry]\nenabled = false\n")
        run = start_child(
            [
                *STACK,
                "run",
                "--map",
                f"{stem}.map.csv",
                "--route",
                f"{stem}.route.csv",
                "--plan",
                f"{stem}.plan.csv",
                "--config",
                str(config),
                "--status-s",
                "0",
                "-i",
                "zenoh",
                "-c",
                channel,
                "--bus-kwargs",
                f"connect={ep}",
                "--json",
            ],
            env,
        )
        out, err = vehicle.communicate(timeout=400)
        assert vehicle.returncode == 0, err
        car = json.loads(out)
        run.send_signal(signal.SIGINT)
        run_out, run_err = run.communicate(timeout=60)
        assert run.returncode == 0, run_err
        stack = json.loads(run_out)
    finally:
        for proc in (vehicle, run):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.communicate()
    # the stretch was driven to its end, on the stack's commands, every one valid
    assert car["reached_end"] and car["final_s_m"] >= STRETCH_M
    assert car["command_frames"] > 0.8 * car["driven_s"] / 0.2
    assert car["commands_rejected"] == {} and car["commands"] == car["command_frames"]
    assert set(car["modes"]) <= {"TRACKING", "SAFE_COAST", "SAFE_BRAKE", "FALLBACK"}
    assert math.isfinite(car["energy_kwh"]) and car["energy_kwh"] > 0
    # the stack used every frame it got (none rejected): at most those the vehicle sent,
    # at least those it sent while driving; it computed every command the vehicle applied
    assert stack["frames_rejected"] == {} and stack["frames"] == stack["frames_used"]
    sent_driving = car["frames_sent"] * car["driven_s"] / (car["steps"] * 0.01)
    assert 0.99 * sent_driving <= stack["frames"] <= car["frames_sent"]
    assert stack["commands"] >= car["commands"]

    # the same stretch and inputs in simulate --closed-loop's loop, in one process
    scenario = closed_loop_scenario("urban-12km", 0)
    scenario = replace(
        scenario,
        prior_map=load_grade_map(Path(f"{stem}.map.csv")),
        route=load_route(Path(f"{stem}.route.csv")),
    )
    ref = run_closed_loop(
        scenario, load_config(config), load_plan(Path(f"{stem}.plan.csv")), s_end=STRETCH_M
    )
    e_ref = ref.energy_kwh()
    print(
        f"\nclosed loop over the bus: {car['energy_kwh']:.5f} kWh in {car['driven_s']:.1f} s "
        f"({car['commands']} commands, late steps {car['late_steps']}, max lag "
        f"{car['max_lag_s'] * 1e3:.1f} ms); in one process: {e_ref:.5f} kWh in "
        f"{ref.t[-1]:.1f} s ({len(ref.commands)} commands): "
        f"{100 * (car['energy_kwh'] / e_ref - 1):+.1f} %"
    )
