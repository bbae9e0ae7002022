"""Benchmark: the live loop (``live.run_loop``) on a python-can ``virtual`` bus under load.

A sender thread plays the hilly drive's frames at their own rates (wheel speeds 50 Hz,
IMU 100 Hz, reference 10 Hz) plus filler frames on ids the stack does not read, paced
every millisecond to a total rate; the stack's loop runs in another thread on its own
bus of the same channel. The stack's bus has a bounded receive queue
(``RX_QUEUE`` frames, about a SocketCAN socket's default buffer): a frame that finds it
full is a drop, as in the kernel.

- full load: a 500 kbit/s bus carries about 4,000 frames/s of 8 bytes (issue 7):
  frame-to-command latency (the input frame's bus timestamp to the command handed to the
  bus), frame-to-done latency of every frame, CPU of the loop's thread, drops;
- ramp: the total rate is raised step by step; the highest step without a drop is the
  highest sustained rate. The sender shares the interpreter (GIL) with the loop, so the
  rate it reaches is reported with the one it aimed at.

Usage: ``python -m vehicle_stack.bench.live_loop [--quick]``.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import can
from can.interfaces.virtual import VirtualBus

from vehicle_stack.bench import benchlib
from vehicle_stack.config import Config
from vehicle_stack.io.logs import read_log
from vehicle_stack.stack.live import run_loop

RX_QUEUE = 512  # frames
FULL_LOAD = 4000  # frames/s on a 500 kbit/s bus
FILLER_IDS = tuple(range(0x300, 0x340))
RAMP = (4000, 8000, 12000, 16000, 24000, 32000, 40000, 48000, 64000)


class TimedBus(VirtualBus):
    """The stack's bus, timing each frame: bus timestamp to processed (next recv) and to
    the command it produced (send)."""

    def __init__(self, channel: str, command_id: int) -> None:
        super().__init__(channel=channel, rx_queue_size=RX_QUEUE)
        self.command_id = command_id
        self.last: can.Message | None = None
        self.done_s: list[float] = []
        self.command_s: list[float] = []

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self.last is not None:
            self.done_s.append(time.time() - self.last.timestamp)
        self.last = super().recv(timeout)
        return self.last

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        super().send(msg, timeout)
        if msg.arbitration_id == self.command_id and self.last is not None:
            self.command_s.append(time.time() - self.last.timestamp)


def drive_frames() -> list[tuple[float, can.Message]]:
    frames = list(read_log(benchlib.HILLY))
    t0 = frames[0].timestamp
    return [(f.timestamp - t0, f) for f in frames]


def send_phase(
    bus: VirtualBus, drive: list[tuple[float, can.Message]], rate: float, seconds: float
) -> dict[str, float]:
    """Drive frames at their times plus filler up to ``rate`` frames/s in total."""
    filler_rate = max(rate - 160.0, 0.0)  # the drive carries about 160 frames/s
    filler = [
        can.Message(arbitration_id=i, is_extended_id=False, data=bytes(8)) for i in FILLER_IDS
    ]
    sent = drops = i_drive = n_fill = 0
    start = time.perf_counter()
    t_drive0 = drive[0][0]
    while True:
        now = time.perf_counter() - start
        if now >= seconds:
            break
        due = []
        while i_drive < len(drive) and drive[i_drive][0] - t_drive0 <= now:
            due.append(drive[i_drive][1])
            i_drive += 1
        while n_fill < filler_rate * now:
            due.append(filler[n_fill % len(filler)])
            n_fill += 1
        for msg in due:
            try:
                bus.send(msg, timeout=0)
                sent += 1
            except can.CanError:
                drops += 1
        time.sleep(0.0005)
    wall = time.perf_counter() - start
    return {"sent": sent, "drops": drops, "wall_s": wall, "achieved_rate": (sent + drops) / wall}


def run_at(rate: float, seconds: float, drive: list[tuple[float, can.Message]]) -> dict[str, Any]:
    pipeline = benchlib.stack_pipeline(benchlib.HILLY, Config())
    codec = pipeline.codec
    assert codec.profile.command is not None
    cmd_id = codec.messages[codec.profile.command.message].frame_id
    channel = f"bench-{rate}-{time.monotonic_ns()}"
    stack_bus = TimedBus(channel, cmd_id)
    sender = VirtualBus(channel=channel)
    stop = threading.Event()
    cpu: dict[str, float] = {}

    def loop() -> None:
        c0 = time.thread_time()
        run_loop(stack_bus, pipeline, stop)
        cpu["s"] = time.thread_time() - c0

    th = threading.Thread(target=loop, name="stack-loop")
    th.start()
    wall0 = time.perf_counter()
    sent = send_phase(sender, drive, rate, seconds)
    deadline = time.monotonic() + 5.0
    while stack_bus.queue.qsize() > 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    stop.set()
    th.join()
    wall = time.perf_counter() - wall0
    sender.shutdown()
    stack_bus.shutdown()
    return {
        "rate_target": rate,
        **sent,
        "processed": pipeline.frames,
        "commands": len(stack_bus.command_s),
        "command_latency": benchlib.dist_us(stack_bus.command_s or [float("nan")]),
        "frame_latency": benchlib.dist_us(stack_bus.done_s or [float("nan")]),
        "loop_cpu_pct_of_core": 100.0 * cpu["s"] / wall,
    }


def main() -> None:
    args = benchlib.parser(__doc__).parse_args()
    drive = drive_frames()
    full = run_at(FULL_LOAD, 3.0 if args.quick else 20.0, drive)
    ramp = []
    best = 0.0
    for rate in RAMP[:3] if args.quick else RAMP:
        r = run_at(rate, 0.5 if args.quick else 2.0, drive)
        ramp.append({k: r[k] for k in ("rate_target", "achieved_rate", "sent", "drops")})
        if r["drops"] > 0:
            break
        best = r["achieved_rate"]
    lat = full["command_latency"]
    met = full["drops"] == 0 and lat["p99_us"] <= 1000.0 and full["loop_cpu_pct_of_core"] <= 25.0
    rows = [
        benchlib.row(
            "live loop at full load, frame-to-command p99, us",
            lat["p99_us"],
            "us",
            "bus frame rate, frames/s",
            None,
            "0 drops, p99 <= 1 ms, CPU <= 25 %",
            met,
            False,
            f"{full['achieved_rate']:.0f} frames/s, p50 {lat['p50_us']:.0f} us over "
            f"{full['commands']} commands, drops {full['drops']}, "
            f"CPU {full['loop_cpu_pct_of_core']:.1f} % of a core",
        ),
        benchlib.row(
            "live loop: highest sustained rate before the first drop, frames/s",
            best,
            "frames/s",
            "full 500 kbit/s bus",
            float(FULL_LOAD),
            ">= 40,000 frames/s",
            best >= 40000.0,
            True,
        ),
    ]
    benchlib.emit({"figure": "live_loop", "full_load": full, "ramp": ramp, "rows": rows})


if __name__ == "__main__":
    main()
