"""The live loop on a python-can virtual bus: frames in, commands out, safe stop."""

from __future__ import annotations

import threading
from pathlib import Path

import can
import pytest

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.grade_map import GradeMap
from vehicle_stack.live import open_bus, run_loop
from vehicle_stack.logs import read_log
from vehicle_stack.messages import CommandMode
from vehicle_stack.pipeline import Pipeline
from vehicle_stack.planning.reference import References
from vehicle_stack.planning.route import Route

REPLAY = Path(__file__).resolve().parents[1] / "replay"


def test_live_loop_on_a_virtual_bus_commands_and_stops_safely() -> None:
    codec = Codec(load_profile("vehicle_stack"))
    gm = GradeMap.load_csv(REPLAY / "paper-sim.map.csv")
    refs = References(Route.load_csv(REPLAY / "paper-sim.route.csv"), gm)
    pipeline = Pipeline(Config(), codec, gm, refs)
    stack_bus = open_bus("virtual", "vs-live-test")
    peer = can.Bus(interface="virtual", channel="vs-live-test")
    stop = threading.Event()
    result: dict = {}
    loop = threading.Thread(
        target=lambda: result.setdefault("s", run_loop(stack_bus, pipeline, stop))
    )
    loop.start()
    frames = list(read_log(REPLAY / "paper-sim.log"))
    t0 = frames[0].timestamp
    for msg in can.MessageSync([f for f in frames if f.timestamp - t0 < 3.0], timestamps=True):
        peer.send(msg)
    # then the inputs stop: the watchdog must take over within 3 control periods
    received = []
    deadline = 0.2 * 3 + 0.5
    while (m := peer.recv(timeout=deadline)) is not None and len(received) < 200:
        received.append(m)
        if m.arbitration_id == 0x200 and len(received) > 25:
            break
    stop.set()
    loop.join(timeout=5)
    while (m := peer.recv(timeout=0.2)) is not None:
        received.append(m)
    stack_bus.shutdown()
    peer.shutdown()
    cmds = [m for m in received if m.arbitration_id == 0x200]
    assert (0x200, False) not in codec.rx  # the stack's own command is output, not input
    dbc = codec.messages["VS_FORCE_CMD"]
    modes = [CommandMode(int(dbc.decode(m.data, decode_choices=False)["MODE"])) for m in cmds]
    assert len(cmds) >= 10
    assert CommandMode.TRACKING in modes
    assert modes[-1] == CommandMode.SAFE_COAST  # the stop command
    assert result["s"].sent == len(pipeline.commands) + pipeline._status_counter
    assert any(c.mode == CommandMode.SAFE_COAST for c in pipeline.commands[:-1])


def test_open_bus_names_the_bus_when_it_cannot() -> None:
    with pytest.raises(InputError, match="nosuch:can9"):
        open_bus("nosuch", "can9")
