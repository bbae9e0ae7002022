"""The bus options are python-can's (``can.cli``): parsed by its helpers, a real bus opened
from the namespace; ``--help`` of the whole command still loads no python-can."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import can
import pytest

from vehicle_stack.cli import build_parser, main
from vehicle_stack.commands._bus import open_bus_from_args
from vehicle_stack.errors import InputError


def parse(line: str) -> argparse.Namespace:
    return build_parser().parse_args(line.split())


def test_run_takes_python_cans_bus_options() -> None:
    args = parse(
        "run -i virtual -c vs-opt -b 500000 --fd --data-bitrate 2000000 "
        "--bus-kwargs receive_own_messages=True rx_queue_size=7"
    )
    assert (args.interface, args.channel, args.bitrate) == ("virtual", "vs-opt", 500000)
    assert args.fd is True and args.data_bitrate == 2_000_000
    assert args.bus_kwargs == {"receive_own_messages": True, "rx_queue_size": 7}
    # the long options are the contract: they keep working
    long = parse("run --interface virtual --channel vs-opt")
    assert (long.interface, long.channel) == ("virtual", "vs-opt")
    assert "bitrate" not in long  # python-can's: absent unless given


def test_timing_is_parsed_by_python_can_and_prints_nothing_on_stdout(
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = parse(
        "replay x.blf -i virtual --timing f_clock=8000000 tseg1=5 tseg2=2 sjw=2 brp=2 nof_samples=1"
    )
    assert isinstance(args.timing, can.BitTiming)
    assert args.timing.bitrate == 500_000
    assert capsys.readouterr().out == ""  # python-can prints it; here on stderr


def test_a_virtual_bus_opened_from_the_namespace_with_bitrate_and_kwargs() -> None:
    args = parse("run -i virtual -c vs-ns -b 250000 --bus-kwargs receive_own_messages=True")
    bus = open_bus_from_args(args)
    peer = can.Bus(interface="virtual", channel="vs-ns")
    try:
        assert bus.channel_info == "Virtual bus channel vs-ns"
        msg = can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False)
        bus.send(msg)
        own = bus.recv(timeout=1.0)  # receive_own_messages=True reached the bus
        got = peer.recv(timeout=1.0)
        assert own is not None and own.arbitration_id == 0x123
        assert got is not None and bytes(got.data) == b"\x01\x02"
    finally:
        bus.shutdown()
        peer.shutdown()


def test_a_bus_that_cannot_open_is_an_input_error_naming_it() -> None:
    args = parse("run -i socketcan -c nosuch9")
    with pytest.raises(InputError, match="socketcan:nosuch9"):
        open_bus_from_args(args).shutdown()


def test_replay_sends_on_no_bus_unless_an_interface_is_named(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # a channel alone would let python-can's config pick the interface: refused
    assert main(["replay", "missing.blf", "-c", "vcan0"]) == 2
    assert "-i/--interface" in capsys.readouterr().err


def test_top_level_help_loads_no_python_can_but_run_help_shows_its_options() -> None:
    code = (
        "import json, sys\n"
        "from vehicle_stack.cli import build_parser\n"
        "p = build_parser()\n"
        "before = 'can' in sys.modules\n"
        "sub = p._subparsers._group_actions[0].choices['run']\n"
        "text = sub.format_help()\n"
        "print(json.dumps([before, 'can' in sys.modules, '-b BITRATE' in text]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == [False, True, True]
