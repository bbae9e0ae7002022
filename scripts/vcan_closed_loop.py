"""`play` and `vehicle` driving `run` in two processes over a real kernel vcan0, with
candump (can-utils) logging the bus; figures as JSON on stdout.

    .venv/bin/python scripts/vcan_closed_loop.py OUTDIR [--analyse-only]

Where this machine's kernel has vcan0 the guest part runs here; otherwise inside
scripts/vcan_vm.sh (Debian's kernel under QEMU TCG, one boot for both parts). In there:

1. play: `vehicle-stack run -i socketcan -c vcan0` on the bundled paper-sim drive, and
   `vehicle-stack play` of its first PLAY_S seconds `--realtime` into vcan0;
2. closed loop: `run` on the stack inputs of `urban-12km` (seed 0), then
   `vehicle-stack vehicle --to-s STRETCH_M` on vcan0: the plant and sensors answering
   the stack's force commands until the car passes the end of the stretch.

Each process is forked from this script's one Python in the guest after its imports
(`guest`). `run` starts before the sender each time, so every frame sent must reach it. Before it
is stopped it is left to catch up: under TCG the stack handles fewer frames a second
than the bus carries and the rest wait in its socket (16 MB receive buffers, so that the
kernel drops none).

Checked on candump's record (`checks`): the frames the senders sent are those on the
bus (play: the log's, in order), every frame on the bus reached `run` and was used,
every command frame decodes with a valid checksum and a consecutive rolling counter, the
car reached the end of the stretch applying every command it got, all TRACKING (no safe
fallback), both processes exit 0. Measured (`figures`): the
energy against `simulate --closed-loop`'s loop (`run_closed_loop`) on the same stretch
and inputs, computed here on the host; the vehicle's pacing (plant time against wall
time, late steps, worst lag); the stack's lag behind the bus (its loop latency: a
frame's kernel rx stamp to its command handed to the bus). `--analyse-only` reads an
OUTDIR a run left and prints its figures again. Exit 0 when every check holds, 1 if
not.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import can
import numpy as np

from vehicle_stack.can.codec import Codec, Rejected
from vehicle_stack.can.profile import load_profile
from vehicle_stack.can.rx_checks import RxChecks
from vehicle_stack.config import load_config
from vehicle_stack.io.logs import read_log, write_log
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.route_files import load_plan, load_route
from vehicle_stack.messages import CommandMode
from vehicle_stack.sim.closed_loop import DEFAULT_GAMMA, closed_loop_scenario, run_closed_loop
from vehicle_stack.sim.run import PLANT_DT
from vehicle_stack.sim.vehicle import write_stack_inputs
from vehicle_stack.stack.clock import CLOCK_STEP_FRAMES

ROOT = Path(__file__).resolve().parents[1]
REPLAY = ROOT / "replay"
PLAY_S = 10.0  # of paper-sim.log played
SCENARIO, SEED, STRETCH_M = "urban-12km", 0, 250.0  # tests/system/test_vehicle_on_a_bus.py's
MAX_PLANT_S = 180.0
STACK_IDS = (0x200, 0x300)  # the stack's command and status frames


def prepare(out: Path) -> list[can.Message]:
    """The files the guest reads: the part of the log played, the stack inputs of the
    closed loop (as `vehicle --stack-inputs` writes them), Zenoh off in both configs (the
    health log stays; the Zenoh path is tested on the host)."""
    frames = list(read_log(REPLAY / "paper-sim.log"))
    part = [f for f in frames if f.timestamp - frames[0].timestamp < PLAY_S]
    write_log(out / "play.log", part)
    telemetry_off = "\n[telemetry]\nenabled = false\n"
    (out / "play.toml").write_text(telemetry_off)
    inputs = write_stack_inputs(
        closed_loop_scenario(SCENARIO, SEED), out / "veh", 0.0, DEFAULT_GAMMA
    )
    config = Path(inputs["config"])
    config.write_text(config.read_text() + telemetry_off)
    return part


def guest(out: Path) -> None:
    """In the VM (or on a host with vcan0): the two parts. Each process is forked from
    this one after its imports (each `python -m vehicle_stack` over 9p under TCG took 3
    to 4 min on this busy host): `run` first, then the sender once `run` is on the bus;
    candump logs the bus all along."""
    import signal
    import time

    import can.interfaces.socketcan  # noqa: F401

    import vehicle_stack.stack.build
    import vehicle_stack.stack.live
    import vehicle_stack.stack.play
    import vehicle_stack.telemetry.publisher  # noqa: F401  (what the commands import)
    from vehicle_stack.cli import main as cli

    # a socket buffer for minutes of this bus: the stack may fall behind under TCG, and
    # with the default ~200 kB the kernel drops what does not fit
    for knob in ("rmem_max", "rmem_default"):
        Path(f"/proc/sys/net/core/{knob}").write_text("16777216\n")
    bus = ["-i", "socketcan", "-c", "vcan0"]

    def fork(name: str, argv: list[str]) -> int:
        for suffix in ("json", "err"):
            (out / f"{name}.{suffix}").write_text("")  # there before the child writes
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid:
            return pid
        for fd, suffix in ((1, "json"), (2, "err")):
            os.dup2(os.open(out / f"{name}.{suffix}", os.O_WRONLY | os.O_CREAT | os.O_TRUNC), fd)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        code = 1
        try:
            code = cli([*argv, *bus])
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)

    def wait(pid: int) -> int:
        return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])

    def until(ready: object, limit_s: float = 900.0) -> None:
        t_end = time.time() + limit_s
        while not ready() and time.time() < t_end:  # type: ignore[operator]
            time.sleep(0.5)

    def health_frames(name: str) -> int:
        lines = (out / f"{name}-health.jsonl").read_text().splitlines()
        return int(json.loads(lines[-1])["payload"]["frames"]) if lines else 0

    def part(name: str, run_argv: list[str], sender: str, sender_argv: list[str]) -> None:
        stamps: dict[str, float] = {}
        with open(out / f"{name}-bus.log", "wb") as log:
            dump = subprocess.Popen(["candump", "-D", "-L", "vcan0"], stdout=log)
            health = out / f"{name}-health.jsonl"
            health.write_text("")
            stack = fork(f"{name}-run", [*run_argv, "--health-log", str(health)])
            until(lambda: "running on" in (out / f"{name}-run.err").read_text())
            stamps["sender_start"] = time.time()
            rc_sender = wait(fork(sender, sender_argv))
            stamps["sender_end"] = time.time()
            n = 0
            if rc_sender == 0:
                sent = json.loads((out / f"{sender}.json").read_text())
                n = sent["sent"] if "sent" in sent else sent["frames_sent"]
            # the stack catches up with what waits in its socket (its health: 1 Hz)
            until(lambda: health_frames(name) >= n, 600.0)
            stamps["settled"] = time.time()
            os.kill(stack, signal.SIGINT)
            rc_stack = wait(stack)
            time.sleep(0.5)
            dump.terminate()
            dump.wait()
        (out / f"{name}-guest.json").write_text(
            json.dumps({"rc_sender": rc_sender, "rc_stack": rc_stack, **stamps})
        )

    common = ["run", "--status-s", "0", "--json"]
    part(
        "play",
        [
            *common,
            "--map",
            str(REPLAY / "paper-sim.map.csv"),
            "--route",
            str(REPLAY / "paper-sim.route.csv"),
            "--config",
            str(out / "play.toml"),
        ],
        "play",
        ["play", str(out / "play.log"), "--realtime", "--json"],
    )
    part(
        "loop",
        [
            *common,
            "--map",
            str(out / "veh.map.csv"),
            "--route",
            str(out / "veh.route.csv"),
            "--plan",
            str(out / "veh.plan.csv"),
            "--config",
            str(out / "veh.toml"),
        ],
        "vehicle",
        [
            "vehicle",
            "--scenario",
            SCENARIO,
            "--seed",
            str(SEED),
            "--to-s",
            str(STRETCH_M),
            "--max-duration-s",
            str(MAX_PLANT_S),
            "--status-s",
            "0",
            "--json",
        ],
    )


def run_guest(out: Path) -> None:
    me = f"{sys.executable} {Path(__file__).resolve()} --guest {out}"
    env = "PYTHONDONTWRITEBYTECODE=1 VEHICLE_STACK_PROGRESS=0 OPENBLAS_NUM_THREADS=1"
    inner = f"export PATH=$PATH:/usr/sbin:/sbin {env}\n{me}\n"
    if Path("/sys/class/net/vcan0").exists():
        subprocess.run(["sh", "-c", inner], check=True, cwd=ROOT)
        return
    missing = [
        t for t in ("qemu-system-x86_64", "busybox", "cpio", "candump") if not shutil.which(t)
    ]
    if missing:
        sys.exit(f"vcan_closed_loop: missing {', '.join(missing)} (scripts/bootstrap.sh --test)")
    vm = subprocess.run(
        [str(ROOT / "scripts" / "vcan_vm.sh"), str(out), inner],
        check=False,
        env={"VCAN_VM_TIMEOUT": "2400", **os.environ},
    )
    if vm.returncode != 0:
        sys.exit(f"vcan_closed_loop: the VM run failed ({vm.returncode}): see {out}/console.log")


def commands_on_bus(frames: list[can.Message]) -> dict[str, Any]:
    """Every command frame on the bus decoded as a receiver would: checksum, rolling
    counter (a repeat is rejected, a jump counted), the mode."""
    codec = Codec(load_profile("vehicle_stack"))
    cmd = codec.profile.command
    assert cmd is not None
    rx = codec.checks_of(cmd.message)
    checks = RxChecks()
    rejected: Counter[str] = Counter()
    modes: Counter[str] = Counter()
    forces = []
    cmds = [f for f in frames if f.arbitration_id == rx.frame_id]
    not_tracking: list[int] = []  # where in the commands
    for i, f in enumerate(cmds):
        try:
            values = codec.decode(rx, f.data)
            checks.check_counter(rx, values)
        except Rejected as r:
            rejected[r.reason] += 1
            continue
        mode = CommandMode(int(values[cmd.mode]))
        modes[mode.name] += 1
        if mode != CommandMode.TRACKING:
            not_tracking.append(i)
        forces.append(values[cmd.force])
    return {
        "frames": len(cmds),
        "valid": len(cmds) - sum(rejected.values()),
        "rejected": dict(rejected),
        "counter_gaps": checks.counter_gaps[rx.name],
        "modes": dict(sorted(modes.items())),
        "not_tracking_at": not_tracking,
        "max_abs_force_n": max((abs(u) for u in forces), default=0.0),
    }


def stack_lag(health_log: Path) -> dict[str, Any]:
    """The stack's loop latency over its health messages (one a second of frame time):
    the worst and the median of the per-second p50, the worst max, in ms."""
    health = [json.loads(line)["payload"] for line in health_log.read_text().splitlines()]
    lat = [h["loop_latency"] for h in health if h["loop_latency"]["n"]]
    p50 = np.array([x["p50_us"] for x in lat]) / 1e3
    return {
        "health_messages": len(health),
        "stack_states": sorted({str(h["state"]) for h in health}),
        "estimator_modes": sorted({str(h["estimator_mode"]) for h in health}),
        "bus_states": sorted({str(h["bus"]["state"]) for h in health}),
        "solver_failures": health[-1]["solver_failures"] if health else None,
        "timestamp_gaps": health[-1]["timestamp_gaps"] if health else None,
        "fault_events": health[-1]["fault_events"] if health else None,
        "loop_latency_p50_ms_median": float(np.median(p50)) if lat else None,
        "loop_latency_p50_ms_max": float(p50.max()) if lat else None,
        "loop_latency_max_ms": max(x["max_us"] for x in lat) / 1e3 if lat else None,
    }


def every_frame_used(stack: dict[str, Any], lag: dict[str, Any]) -> bool:
    """Every frame the stack received used, but those of its gaps: a guest stalled over
    MAX_GAP_S (its vCPUs not run on a busy host, the guest clock going on) hands the stack
    frames that far ahead of its clock, and CLOCK_STEP_FRAMES of them confirm the jump
    (rejected as ``timestamp_ahead``, counted in ``timestamp_gaps``)."""
    rejected = stack["frames_rejected"]
    return (
        stack["frames_used"] + sum(rejected.values()) == stack["frames"]
        and set(rejected) <= {"timestamp_ahead"}
        and rejected.get("timestamp_ahead", 0) == CLOCK_STEP_FRAMES * lag["timestamp_gaps"]
    )


def split(bus_log: Path) -> tuple[list[can.Message], list[can.Message]]:
    """candump's record: the stack's frames and the others'."""
    frames = list(can.LogReader(str(bus_log)))
    stack = [f for f in frames if f.arbitration_id in STACK_IDS]
    return stack, [f for f in frames if f.arbitration_id not in STACK_IDS]


def _guest(out: Path, name: str) -> dict[str, float]:
    """The guest's exit codes and wall-clock stamps of a part."""
    return dict(json.loads((out / f"{name}-guest.json").read_text()))


def analyse_play(out: Path, part: list[can.Message]) -> dict[str, Any]:
    played = json.loads((out / "play.json").read_text())
    stack = json.loads((out / "play-run.json").read_text())
    from_stack, inputs = split(out / "play-bus.log")
    same = [(f.arbitration_id, bytes(f.data)) for f in inputs] == [
        (f.arbitration_id, bytes(f.data)) for f in part
    ]
    cmds = commands_on_bus(from_stack)
    lag = stack_lag(out / "play-health.jsonl")
    g = _guest(out, "play")
    checks = {
        "processes_exit_0": g["rc_sender"] == g["rc_stack"] == 0,
        "play_sent_every_frame": played["frames"] == played["sent"] == len(part),
        "bus_carries_the_log_in_order": same,
        "stack_received_every_frame": stack["frames"] == len(inputs) == played["sent"],
        "stack_used_every_frame_but_the_gaps": every_frame_used(stack, lag),
        "stack_sent_what_the_bus_carries": stack["bus"]["sent"] == len(from_stack),
        "every_command_valid": cmds["frames"] > 0 and cmds["valid"] == cmds["frames"],
        "command_counters_consecutive": cmds["counter_gaps"] == 0,
        "stack_computed_commands": stack["commands"] >= 0.8 * PLAY_S / 0.2,
    }
    figures = {
        "log_frames": len(part),
        "log_s": PLAY_S,
        "play": {k: played[k] for k in ("frames", "sent", "not_sent", "wall_s")},
        "bus_frames_in": len(inputs),
        "bus_frames_from_stack": len(from_stack),
        "stack": {k: stack[k] for k in ("frames", "frames_used", "frames_rejected", "commands")},
        "commands_on_bus": cmds,
        "play_process_wall_s": g["sender_end"] - g["sender_start"],
        "stack_catch_up_s": g["settled"] - g["sender_end"],
        **lag,
    }
    return {"checks": checks, "figures": figures}


def reference_energy(out: Path) -> tuple[float, float, int]:
    """`simulate --closed-loop`'s loop on the same stretch and inputs (one process)."""
    scenario = replace(
        closed_loop_scenario(SCENARIO, SEED),
        prior_map=load_grade_map(out / "veh.map.csv"),
        route=load_route(out / "veh.route.csv"),
    )
    ref = run_closed_loop(
        scenario, load_config(out / "veh.toml"), load_plan(out / "veh.plan.csv"), s_end=STRETCH_M
    )
    return ref.energy_kwh(), float(ref.t[-1]), len(ref.commands)


def analyse_loop(out: Path) -> dict[str, Any]:
    car = json.loads((out / "vehicle.json").read_text())
    stack = json.loads((out / "loop-run.json").read_text())
    from_stack, from_car = split(out / "loop-bus.log")
    cmds = commands_on_bus(from_stack)
    # the commands the car applied, on the bus: those before the last it received
    applied = commands_on_bus(from_stack[: car["frames_received"]])
    e_ref, t_ref, n_ref = reference_energy(out)
    plant_s = car["steps"] * PLANT_DT
    lag = stack_lag(out / "loop-health.jsonl")
    g = _guest(out, "loop")
    checks = {
        "processes_exit_0": g["rc_sender"] == g["rc_stack"] == 0,
        "car_reached_end_of_stretch": car["reached_end"] and car["final_s_m"] >= STRETCH_M,
        "car_applied_every_command": car["commands_rejected"] == {}
        and car["commands"] == car["command_frames"] > 0.8 * car["driven_s"] / 0.2,
        "bus_carries_what_the_car_sent": len(from_car) == car["frames_sent"],
        "bus_carries_what_the_stack_sent": len(from_stack) == stack["bus"]["sent"],
        "car_received_the_stack_frames": car["frames_received"] <= len(from_stack)
        and applied["frames"] == car["command_frames"],
        "stack_received_every_frame": stack["frames"] == car["frames_sent"],
        "stack_used_every_frame_but_the_gaps": every_frame_used(stack, lag),
        "every_command_valid": cmds["frames"] > 0 and cmds["valid"] == cmds["frames"],
        "command_counters_consecutive": cmds["counter_gaps"] == 0,
        "no_safe_fallback_while_driving": set(applied["modes"]) == {"TRACKING"},
        "energy_finite_positive": bool(np.isfinite(car["energy_kwh"]) and car["energy_kwh"] > 0),
    }
    figures = {
        "stretch_m": STRETCH_M,
        "energy_kwh": car["energy_kwh"],
        "energy_one_process_kwh": e_ref,
        "energy_difference_pct": 100.0 * (car["energy_kwh"] / e_ref - 1.0),
        "driven_s": car["driven_s"],
        "driven_one_process_s": t_ref,
        "commands": car["commands"],
        "commands_one_process": n_ref,
        "modes_applied": applied["modes"],
        "commands_on_bus": cmds,
        "car": {
            k: car[k]
            for k in ("final_s_m", "frames_sent", "frames_received", "late_steps", "max_lag_s")
        },
        "plant_s": plant_s,
        "vehicle_wall_s": car["wall_s"],
        "realtime_factor": plant_s / car["wall_s"],  # 1: the plant kept real time
        "vehicle_process_wall_s": g["sender_end"] - g["sender_start"],
        "stack_catch_up_s": g["settled"] - g["sender_end"],
        "stack": {k: stack[k] for k in ("frames", "frames_used", "frames_rejected", "commands")},
        **lag,
    }
    return {"checks": checks, "figures": figures}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("outdir", type=Path, help="where the guest writes its logs")
    ap.add_argument("--guest", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--analyse-only", action="store_true", help="figures of a finished run")
    args = ap.parse_args()
    out = args.outdir.resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.guest:
        guest(out)
        return 0
    part = prepare(out)
    if not args.analyse_only:
        run_guest(out)
    result: dict[str, Any] = {
        "kernel_vcan": "host" if Path("/sys/class/net/vcan0").exists() else "qemu",
        "play": analyse_play(out, part),
        "closed_loop": analyse_loop(out),
    }
    result["ok"] = all(
        all(part["checks"].values()) for part in (result["play"], result["closed_loop"])
    )
    print(json.dumps(result, indent=2))
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
