"""``vehicle-stack run --interface virtual`` as a process with its vehicle beside it.

python-can's virtual bus lives inside one process, so the vehicle side runs here as
threads on the same channel: one plays a recorded drive onto the bus in real time, one
writes every frame the stack sends to a candump log (flushed per frame). Then the real
CLI runs until SIGTERM/SIGINT; its exit code is this process's.

    python tests/faults/live_stack.py DRIVE.log SENT.log -- run --interface virtual ...
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import can

from vehicle_stack.cli import main
from vehicle_stack.io.logs import read_log


def play(channel: str, drive: Path, stop: threading.Event) -> None:
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        for msg in can.MessageSync(read_log(drive), timestamps=True):
            if stop.is_set():
                break
            bus.send(msg)
    finally:
        bus.shutdown()


def record(channel: str, out: Path, stop: threading.Event) -> None:
    bus = can.Bus(interface="virtual", channel=channel)
    with out.open("w") as f:
        while True:
            msg = bus.recv(timeout=0.05 if not stop.is_set() else 0.2)
            if msg is None:
                if stop.is_set():  # stopped and drained
                    break
                continue
            f.write(f"({msg.timestamp:.6f}) {channel} {msg.arbitration_id:03X}#{msg.data.hex()}\n")
            f.flush()
    bus.shutdown()


def run(drive: Path, sent: Path, argv: list[str]) -> int:
    channel = argv[argv.index("--channel") + 1]
    stop_play, stop_record = threading.Event(), threading.Event()
    recorder = threading.Thread(target=record, args=(channel, sent, stop_record))
    recorder.start()
    player = threading.Thread(target=play, args=(channel, drive, stop_play), daemon=True)
    player.start()
    try:
        rc = main(argv)
    finally:
        stop_play.set()
        stop_record.set()  # the stack's last frames are queued on the bus already
        recorder.join(timeout=5.0)
    return rc


if __name__ == "__main__":
    args = sys.argv[1:]
    sep = args.index("--")
    sys.exit(run(Path(args[0]), Path(args[1]), args[sep + 1 :]))
