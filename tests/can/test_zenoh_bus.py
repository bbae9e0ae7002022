"""The python-can interface plugin ``zenoh`` (``can/zenoh_bus.py``): registered through
python-can's ``can.interface`` entry point, it carries frames between processes over
Zenoh on explicit loopback endpoints. Two processes on it (a script, and python-can's
own player) get every frame of each other, and python-can's logger, joining by name,
records the frames both sent."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import can
import pytest

from tests.conftest import default_sigint
from tests.processes import free_tcp_endpoint
from vehicle_stack.can.zenoh_bus import ZenohBus, pack, unpack
from vehicle_stack.io.logs import read_log, write_log


def test_the_interface_is_registered_with_python_can() -> None:
    from can.interfaces import BACKENDS, VALID_INTERFACES

    assert BACKENDS["zenoh"] == ("vehicle_stack.can.zenoh_bus", "ZenohBus")
    assert "zenoh" in VALID_INTERFACES


@pytest.mark.parametrize(
    "msg",
    [
        can.Message(arbitration_id=0x123, data=b"\x01\x02\x03", is_extended_id=False),
        can.Message(arbitration_id=0x18DAF110, data=bytes(8), is_extended_id=True),
        can.Message(arbitration_id=0x7FF, is_remote_frame=True, dlc=4, is_extended_id=False),
        can.Message(arbitration_id=0x20000004, is_error_frame=True, dlc=8, data=bytes(8)),
        can.Message(
            arbitration_id=0x456,
            data=bytes(range(64)),
            is_fd=True,
            bitrate_switch=True,
            error_state_indicator=True,
            is_extended_id=False,
        ),
    ],
)
def test_a_frame_survives_the_wire(msg: can.Message) -> None:
    sender, got = unpack(pack(msg, 77, 1234.5))
    assert sender == 77 and got.timestamp == 1234.5
    assert got.equals(msg, timestamp_delta=None, check_channel=False, check_direction=False)
    assert len(pack(msg, 77, 0.0)) == 23 + len(msg.data)


def test_two_buses_in_one_process_see_each_other_not_themselves() -> None:
    ep = free_tcp_endpoint()
    a = can.Bus(interface="zenoh", channel="t-inproc", listen=ep)
    b = can.Bus(interface="zenoh", channel="t-inproc", connect=ep, receive_own_messages=True)
    try:
        assert isinstance(a, ZenohBus) and b.peers  # type: ignore[attr-defined]
        time.sleep(0.3)
        b.send(can.Message(arbitration_id=1, data=b"b", is_extended_id=False))
        a.send(can.Message(arbitration_id=2, data=b"a", is_extended_id=False))
        got_a = a.recv(timeout=2.0)
        assert got_a is not None and got_a.arbitration_id == 1
        assert a.recv(timeout=0.3) is None  # not its own
        got_b = [b.recv(timeout=2.0), b.recv(timeout=2.0)]  # its own (asked for) and a's
        assert sorted(m.arbitration_id for m in got_b if m is not None) == [1, 2]
    finally:
        a.shutdown()
        b.shutdown()


RECEIVER = textwrap.dedent(
    """
    import json, sys, can
    ep, channel, n_in, n_out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    bus = can.Bus(interface="zenoh", channel=channel, listen=ep, wait_s=0)
    print("up", flush=True)
    got = []
    while len(got) < n_in:
        msg = bus.recv(timeout=30)
        if msg is None:
            break
        got.append([msg.arbitration_id, msg.data.hex()])
        if len(got) == 1:  # the player is on: send ours, while its frames come
            for i in range(n_out):
                bus.send(can.Message(arbitration_id=0x500 + i % 16, data=i.to_bytes(2, "little"),
                                     is_extended_id=False))
    bus.shutdown()
    print(json.dumps(got), flush=True)
    """
)


def test_two_processes_and_python_cans_logger_on_the_plugin_bus(tmp_path: Path) -> None:
    ep, channel = free_tcp_endpoint(), "t-procs"
    n_play, n_own = 400, 250
    frames = [
        can.Message(
            timestamp=100.0 + 0.002 * i,
            arbitration_id=0x100 + i % 7,
            data=i.to_bytes(4, "little"),
            is_extended_id=False,
        )
        for i in range(n_play)
    ]
    played = tmp_path / "play.log"
    write_log(played, frames)
    recorded = tmp_path / "recorded.log"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    receiver = subprocess.Popen(
        [sys.executable, "-c", RECEIVER, ep, channel, str(n_play), str(n_own)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert receiver.stdout is not None
    assert receiver.stdout.readline().strip() == "up"
    bus_args = ["-i", "zenoh", "-c", channel, "--bus-kwargs", f"connect={ep}"]
    logger_cmd = [sys.executable, "-X", "faulthandler", "-m", "can.logger", *bus_args]
    logger = subprocess.Popen(
        [*logger_cmd, "-f", str(recorded)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        # SIGINT as in a shell: the test process may have it ignored or blocked (seen after
        # other tests of the session), which a child inherits: the logger could not stop
        preexec_fn=default_sigint,
    )
    try:
        assert logger.stdout is not None
        line = ""
        while "Connected to ZenohBus" not in line:
            line = logger.stdout.readline()
            assert line, "can.logger ended"
        time.sleep(0.5)  # the logger's subscriber reaches the hub's routing
        # the endpoint from the environment here (can.player's --bus-kwargs would take
        # its file for a keyword argument)
        player = subprocess.run(
            [sys.executable, "-m", "can.player", "-i", "zenoh", "-c", channel, str(played)],
            capture_output=True,
            text=True,
            timeout=60,
            env={**env, "VEHICLE_STACK_CAN_CONNECT": ep},
        )
        assert player.returncode == 0, player.stderr
        out, _ = receiver.communicate(timeout=60)
        got = json.loads(out.strip().splitlines()[-1])
        # every frame of the player, in its order
        assert got == [[f.arbitration_id, bytes(f.data).hex()] for f in frames]
        # the logger may still be behind: its reader thread takes the frames from the bus's
        # queue, and stopping it drops what is still queued (a loaded host saw 649 of 650
        # with 1 s here)
        time.sleep(5.0)
    finally:
        logger.send_signal(signal.SIGINT)
        try:
            logger.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            logger.send_signal(signal.SIGABRT)  # faulthandler: where it hangs
            _, where = logger.communicate(timeout=30)
            pytest.fail(f"can.logger did not stop on SIGINT:\n{where}")
        finally:
            if receiver.poll() is None:
                receiver.kill()
    rec = list(read_log(recorded))
    by_id = {
        "player": [m for m in rec if 0x100 <= m.arbitration_id < 0x107],
        "script": [m for m in rec if 0x500 <= m.arbitration_id < 0x510],
    }
    assert len(rec) == n_play + n_own
    assert [bytes(m.data) for m in by_id["player"]] == [bytes(f.data) for f in frames]
    assert [int.from_bytes(m.data, "little") for m in by_id["script"]] == list(range(n_own))
