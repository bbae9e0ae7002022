"""The generated frame readers (can/frame_reader.py) against the path they replace.

``rx.read`` against ``read_reference`` (bit_layout or cantools, then the checks one by
one), and ``Codec.receive`` against its steps with the reference decode (``lookup``,
``read_reference``, ``RxChecks.check_counter_value``): the same values (value, type, sign
of zero, order), counters, rejections (reason and message) and counter state, on random,
encoded, damaged and real frames of every shipped profile.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import can
import cantools
import numpy as np
import pytest

from vehicle_stack.bench import benchlib
from vehicle_stack.can.bit_layout import message_layout
from vehicle_stack.can.checksums import SOURCE_NAMES, vs_crc8, vs_crc8_source
from vehicle_stack.can.codec import Codec, Rejected, RxMessage
from vehicle_stack.can.frame_reader import read_reference
from vehicle_stack.can.profile import PROFILE_DIR, load_profile
from vehicle_stack.can.rx_checks import RxChecks
from vehicle_stack.io.logs import read_log

PROFILES = sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))
LOGS = Path(__file__).resolve().parents[3] / "shared" / "data" / "canlogs-eldominio"


def exact(x: Any) -> Any:
    """A value in a form that compares exactly: repr tells 1 from 1.0 and -0.0 from 0.0."""
    if isinstance(x, dict):
        return [(k, type(v).__name__, repr(v)) for k, v in x.items()]
    if isinstance(x, tuple):
        return tuple(exact(v) for v in x)
    return x


def outcome(fn: Callable[..., Any], *args: Any) -> Any:
    try:
        return ("ok", exact(fn(*args)))
    except Rejected as exc:
        return ("rejected", exc.reason, exc.message)
    except Exception as exc:  # a scheme given data of another length than its masks
        return ("raised", type(exc).__name__, str(exc))


def reference_receive(codec: Codec, frame: can.Message, checks: RxChecks) -> tuple:
    """The live path before the generated receivers, step by step."""
    rx = codec.lookup(frame)
    values, counter = read_reference(rx, frame.data)
    checks.check_counter_value(rx, counter)
    return rx, values


def generated(fn: object) -> bool:
    return not isinstance(fn, functools.partial)


def random_values(msg: cantools.database.can.Message, rng: np.random.Generator) -> dict:
    """A value each signal's bits can carry (some DBC ranges are wider than the bits)."""
    out = {}
    for s in msg.signals:
        lo, hi = (
            (-(1 << (s.length - 1)), (1 << (s.length - 1)) - 1)
            if s.is_signed
            else (0, (1 << s.length) - 1)
        )
        out[s.name] = int(rng.integers(lo, hi, endpoint=True)) * s.scale + s.offset
    return out


def encoded(codec: Codec, rx: RxMessage, rng: np.random.Generator, counter: int) -> bytes:
    """A frame of random values with its counter and checksum (a multiplexed message:
    random bytes, cantools encodes only the multiplexor values its DBC defines)."""
    if rx.mux_base is not None:
        return rng.integers(0, 256, rx.length, dtype=np.uint8).tobytes()
    return codec.encode(rx.name, random_values(rx.dbc_message, rng), counter)


def frames_of(codec: Codec, rx: RxMessage, rng: np.random.Generator, n: int) -> Iterator[bytes]:
    """Random bytes (mostly a bad checksum), encoded frames (a good one, random values and
    counters), each with one bit flipped, and frames of the wrong length."""
    for k in range(n):
        yield rng.integers(0, 256, rx.length, dtype=np.uint8).tobytes()
        good = encoded(codec, rx, rng, k)
        yield good
        bad = bytearray(good)
        bad[int(rng.integers(rx.length))] ^= 1 << int(rng.integers(8))
        yield bytes(bad)
    yield bytes(rx.length - 1)
    yield bytes(rx.length + 1)
    yield b""


@pytest.mark.parametrize("profile", PROFILES)
def test_read_gives_the_reference_values_and_rejections(profile: str) -> None:
    codec = Codec(load_profile(profile))
    rng = np.random.default_rng(15)
    for rx in codec.rx.values():
        # every message of plain integer signals has a generated reader
        assert generated(rx.read) == (rx.layout is not None), rx.name
        if not generated(rx.read):
            continue
        seen = set()
        for data in frames_of(codec, rx, rng, 300):
            got = outcome(rx.read, data)
            assert got == outcome(read_reference, rx, data), (rx.name, data.hex())
            seen.add(got[0] if got[0] == "ok" else got[1])
        assert "ok" in seen, rx.name  # the good frames were read, not all rejected


def junk(codec: Codec, rng: np.random.Generator, n: int) -> Iterator[can.Message]:
    """Frames of the profile's messages in order, with repeats, gaps and damage, mixed
    with frames the lookup rejects: error, remote, the other id kind, FD, wrong length,
    unknown ids, the stack's own output."""
    rxs = list(codec.rx.values())
    own = [
        codec.messages[m.message]
        for m in (codec.profile.command, codec.profile.status)
        if m is not None
    ]
    counters = dict.fromkeys((rx.name for rx in rxs), 0)
    for _ in range(n):
        rx = rxs[int(rng.integers(len(rxs)))]
        counters[rx.name] += int(rng.choice([1, 1, 1, 1, 0, 2, 5]))  # on, repeat, gaps
        data = bytearray(encoded(codec, rx, rng, counters[rx.name]))
        kind = rng.choice(["good"] * 6 + ["flip", "error", "remote", "other_kind", "fd", "len"])
        if kind == "flip":
            data[int(rng.integers(len(data)))] ^= 1 << int(rng.integers(8))
        fid, ext = rx.frame_id, rx.is_extended
        if kind == "len":
            data = data[: int(rng.integers(len(data)))]
        if kind == "fd":
            data = data + bytes(4)
        yield can.Message(
            arbitration_id=fid,
            is_extended_id=not ext if kind == "other_kind" else ext,
            is_error_frame=kind == "error",
            is_remote_frame=kind == "remote",
            is_fd=kind == "fd",
            data=data,
            check=False,
        )
        if rng.random() < 0.2:  # an id the profile does not read
            msg = own[int(rng.integers(len(own)))] if own and rng.random() < 0.5 else None
            fid = msg.frame_id if msg is not None else int(rng.integers(0x800))
            yield can.Message(arbitration_id=fid, is_extended_id=False, data=bytes(8))


@pytest.mark.parametrize("profile", PROFILES)
def test_receive_is_lookup_then_reference_decode_then_counter_check(profile: str) -> None:
    codec = Codec(load_profile(profile))
    fast, ref = RxChecks(), RxChecks()
    reasons = set()
    for frame in junk(codec, np.random.default_rng(16), 3000):
        got = outcome(codec.receive, frame, fast)
        assert got == outcome(reference_receive, codec, frame, ref), frame
        reasons.add(got[0] if got[0] == "ok" else got[1])
    assert (fast.last_counter, fast.counter_gaps, fast.lost_frames) == (
        ref.last_counter,
        ref.counter_gaps,
        ref.lost_frames,
    )
    assert {"ok", "error_frame", "remote_frame", "unknown_id", "fd_frame"} <= reasons
    if any(rx.counter is not None for rx in codec.rx.values()):
        assert "counter_repeat" in reasons and fast.counter_gaps


@pytest.mark.parametrize(
    ("profile", "logs"),
    [
        ("vehicle_stack", [benchlib.PAPER_SIM, benchlib.HILLY]),
        ("hyundai_kona", sorted((LOGS / "kona").glob("*.*"))),
        ("hyundai_genesis", sorted((LOGS / "genesis").glob("*.*"))),
    ],
)
def test_receive_on_real_drives_and_logs(profile: str, logs: list[Path]) -> None:
    if not logs:
        pytest.skip(f"real CAN logs not found at {LOGS} (GPL data, read in place)")
    codec = Codec(load_profile(profile))
    ok = 0
    for log in logs:
        fast, ref = RxChecks(), RxChecks()
        for frame in read_log(log):
            got = outcome(codec.receive, frame, fast)
            assert got == outcome(reference_receive, codec, frame, ref), (log.name, frame)
            ok += got[0] == "ok"
    assert ok > 100


EDGE_DBC = """VERSION ""
BO_ 291 EDGE: 8 Vector__XXX
 SG_ NEG : 0|8@1+ (-0.5,0) [0|0] "" Vector__XXX
 SG_ TWICE : 8|8@1+ (2,0) [0|0] "" Vector__XXX
 SG_ BE_SIGNED : 23|12@0- (0.25,-3) [0|0] "" Vector__XXX
 SG_ RAW_SIGNED : 32|7@1- (1,0) [0|0] "" Vector__XXX
 SG_ TOP : 56|8@1- (0.1,0) [0|0] "" Vector__XXX
"""


def test_generated_reader_keeps_cantools_types_signs_and_byte_orders() -> None:
    """A negative scale (0 * -0.5 is -0.0: the offset 0 is added, as cantools does), an
    int scale (ints), Motorola and Intel signals in one frame (cantools' order), signed
    raw values, a signal at the frame's top bits (no mask)."""
    msg = cantools.database.load_string(EDGE_DBC, "dbc").messages[0]
    rx = RxMessage(
        name=msg.name,
        frame_id=msg.frame_id,
        is_extended=False,
        length=8,
        roles=(),
        dbc_message=msg,
        layout=message_layout(msg),
        mux_base=None,
        counter=None,
        checksum=None,
        checksum_fn=None,
        valid=(),
        invalid=(),
        period_s=None,
        timeout_s=None,
    )
    assert generated(rx.read)
    rng = np.random.default_rng(17)
    frames = [bytes(8), bytes([0xFF] * 8)] + [
        rng.integers(0, 256, 8, dtype=np.uint8).tobytes() for _ in range(2000)
    ]
    for data in frames:
        values, counter = rx.read(data)
        assert counter is None
        assert exact(values) == exact(dict(msg.decode(data, decode_choices=False))), data.hex()
    assert repr(rx.read(bytes(8))[0]["NEG"]) == "0.0"


@pytest.mark.parametrize("profile", PROFILES)
def test_generated_functions_have_no_loop_and_show_their_source(profile: str) -> None:
    codec = Codec(load_profile(profile))
    sources = [inspect.getsource(codec.receive)]
    sources += [inspect.getsource(rx.read) for rx in codec.rx.values() if generated(rx.read)]
    for source in sources:
        assert "for " not in source and "while " not in source, source
    # the receiver has a branch for each message of plain integer signals
    assert sum("if frame_id ==" in line for line in sources[0].splitlines()) == sum(
        rx.layout is not None for rx in codec.rx.values()
    )


def test_crc8_source_is_vs_crc8() -> None:
    rng = np.random.default_rng(18)
    for length in (1, 2, 8):
        for _ in range(200):
            frame_id = int(rng.integers(0, 0x800))
            data = rng.integers(0, 256, length, dtype=np.uint8).tobytes()
            expr = vs_crc8_source(frame_id, length)
            assert eval(expr, dict(SOURCE_NAMES), {"data": data}) == vs_crc8(frame_id, data)
