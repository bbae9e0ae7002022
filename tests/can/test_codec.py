"""The stack's own bus: dbc/vehicle_stack.dbc and the codec (counter, CRC-8 checksum,
clamping, lookup, the rx timeouts from the DBC's cycle times)."""

from __future__ import annotations

import itertools

import can
import cantools
import cantools.database
import numpy as np
import pytest

from vehicle_stack.can.checksums import vs_crc8
from vehicle_stack.can.codec import Codec, Rejected, RxMessage, signal_range
from vehicle_stack.can.profile import load_profile

MESSAGES = {
    "VS_WHEEL_SPEEDS": 0x100,
    "VS_IMU": 0x110,
    "VS_REF_POSITION": 0x120,
    "VS_FORCE_CMD": 0x200,
    "VS_STATUS": 0x300,
}
RX_NAMES = ("VS_WHEEL_SPEEDS", "VS_IMU", "VS_REF_POSITION")  # what the stack reads
FRAME_FIELDS = ("COUNTER", "CHECKSUM")


def rx_for(codec: Codec, name: str) -> RxMessage:
    """The RxMessage of a message: via ``codec.lookup`` for the messages the stack reads;
    the stack's own tx messages (command, status) are not inputs, so their RxMessage is
    built by the codec's internal constructor."""
    msg = codec.messages[name]
    if name in RX_NAMES:
        probe = can.Message(arbitration_id=msg.frame_id, is_extended_id=False, data=bytes(8))
        return codec.lookup(probe)
    return codec._rx_message(name, ())


def random_values(msg: cantools.database.can.Message, rng: np.random.Generator) -> dict:
    return {
        s.name: float(rng.uniform(float(s.minimum), float(s.maximum)))
        for s in msg.signals
        if s.name not in FRAME_FIELDS
    }


# ------------------------------------------------------------------------------ the DBC
def test_dbc_loads_strict_with_the_documented_messages(db: cantools.database.can.Database) -> None:
    assert {m.name: m.frame_id for m in db.messages} == MESSAGES
    for msg in db.messages:
        assert msg.length == 8
        assert not msg.is_extended_frame
        names = {s.name for s in msg.signals}
        assert set(FRAME_FIELDS) <= names
        counter = msg.get_signal_by_name("COUNTER")
        assert (counter.start, counter.length, counter.byte_order) == (52, 4, "little_endian")
        checksum = msg.get_signal_by_name("CHECKSUM")
        assert (checksum.start, checksum.length, checksum.byte_order) == (
            56,
            8,
            "little_endian",
        )
        for s in msg.signals:
            assert s.byte_order == "little_endian", (msg.name, s.name)
            assert s.minimum is not None and s.maximum is not None, (msg.name, s.name)


def test_codec_loads_every_dbc_message(codec: Codec) -> None:
    assert {n: m.frame_id for n, m in codec.messages.items()} == MESSAGES
    assert sorted(rx.name for rx in codec.rx.values()) == sorted(RX_NAMES)


# ------------------------------------------------------------------------------ round trip
@pytest.mark.parametrize("name", list(MESSAGES))
def test_random_in_range_values_round_trip(
    codec: Codec, db: cantools.database.can.Database, name: str
) -> None:
    msg = codec.messages[name]
    rx = rx_for(codec, name)
    rng = np.random.default_rng(sum(name.encode()))
    for i in range(200):
        values = random_values(msg, rng)
        frame = codec.frame(name, values, counter=i, t=100.0 + i)
        assert frame.arbitration_id == MESSAGES[name]
        assert not frame.is_extended_id
        assert frame.dlc == 8
        assert frame.timestamp == 100.0 + i
        if name in RX_NAMES:
            assert codec.lookup(frame) == rx
        decoded = codec.decode(rx, frame.data)
        for sig in msg.signals:
            if sig.name in FRAME_FIELDS:
                continue
            half = 0.5 * float(sig.scale)
            assert abs(decoded[sig.name] - values[sig.name]) <= half * (1 + 1e-9), sig.name
        assert decoded["COUNTER"] == i % 16
        assert decoded["CHECKSUM"] == vs_crc8(MESSAGES[name], bytes(frame.data))
        # an independent strict decode by cantools agrees
        strict = db.decode_message(
            frame.arbitration_id, frame.data, decode_choices=False, allow_truncated=False
        )
        assert strict == decoded


def test_quantization_error_is_uniform_over_one_step(codec: Codec) -> None:
    """0.01 m/s wheel-speed resolution: rounding, not truncation (std 0.01/sqrt(12))."""
    rx = rx_for(codec, "VS_WHEEL_SPEEDS")
    rng = np.random.default_rng(3)
    v = rng.uniform(0.0, 80.0, size=2000)
    err = []
    for x in v:
        vals = {"WHEEL_SPEED_FL": x}
        decoded = codec.decode(rx, codec.encode("VS_WHEEL_SPEEDS", vals))
        err.append(decoded["WHEEL_SPEED_FL"] - x)
    err_a = np.asarray(err)
    assert abs(err_a.mean()) < 0.0005
    assert err_a.std() == pytest.approx(0.01 / np.sqrt(12.0), rel=0.1)


@pytest.mark.parametrize("name", list(MESSAGES))
def test_counter_rolls_over_modulo_16(codec: Codec, name: str) -> None:
    rx = rx_for(codec, name)
    seen = []
    for k in range(40):
        decoded = codec.decode(rx, codec.encode(name, {}, counter=k))
        assert decoded["COUNTER"] == k % 16
        seen.append(int(decoded["COUNTER"]))
    assert seen[:17] == [*range(16), 0]


@pytest.mark.parametrize("name", list(MESSAGES))
def test_any_single_bit_flip_fails_the_checksum(codec: Codec, name: str) -> None:
    rx = rx_for(codec, name)
    rng = np.random.default_rng(len(name))
    data = codec.encode(name, random_values(codec.messages[name], rng), counter=5)
    codec.decode(rx, data)  # the clean frame is accepted
    for bit in range(64):
        bad = bytearray(data)
        bad[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(Rejected) as exc:
            codec.decode(rx, bytes(bad))
        assert exc.value.reason == "checksum", bit


@pytest.mark.parametrize(("name", "other"), list(itertools.permutations(MESSAGES, 2)))
def test_checksum_covers_the_frame_id(codec: Codec, name: str, other: str) -> None:
    """The same 8 bytes read under another message's id fail the checksum."""
    rng = np.random.default_rng(7)
    data = codec.encode(name, random_values(codec.messages[name], rng), counter=3)
    with pytest.raises(Rejected) as exc:
        codec.decode(rx_for(codec, other), data)
    assert exc.value.reason == "checksum"


def test_values_beyond_range_are_clamped_on_encode(codec: Codec) -> None:
    cases = {
        "VS_WHEEL_SPEEDS": {"WHEEL_SPEED_FL": 500.0, "WHEEL_SPEED_RR": -3.0},
        "VS_IMU": {"ACCEL_LONG": 1e6, "ACCEL_LAT": -1e6, "YAW_RATE": float("inf")},
        "VS_REF_POSITION": {"REF_DISTANCE": 1e12, "REF_SPEED": -1.0, "REF_VALID": 7.0},
        "VS_FORCE_CMD": {"FORCE_CMD": -1e9, "MODE": 99.0, "V_REF": 1e3},
        "VS_STATUS": {"S_EST": -5.0, "FAULT_FLAGS": 1e9},
    }
    for name, values in cases.items():
        msg = codec.messages[name]
        decoded = codec.decode(rx_for(codec, name), codec.encode(name, values, counter=2))
        for sig_name, value in values.items():
            sig = msg.get_signal_by_name(sig_name)
            expected = float(sig.maximum) if value > float(sig.maximum) else float(sig.minimum)
            assert decoded[sig_name] == pytest.approx(expected, abs=0.5 * float(sig.scale))
        assert decoded["COUNTER"] == 2


def test_a_dbc_range_outside_the_raw_field_is_not_a_clamp() -> None:
    """opendbc's RAV4 ``KINEMATICS.ACCEL_X`` says 0 to 65535 on a 10-bit field (physical
    -18.375 to 18.34 m/s^2): a negative value is encoded as itself, not clamped to 0, and a
    value past the field is clamped to the field's end; a sane DBC range still clamps."""
    toyota = Codec(load_profile("toyota_rav4"))
    msg = toyota.messages["KINEMATICS"]
    sig = msg.get_signal_by_name("ACCEL_X")
    assert (sig.minimum, sig.maximum) == (0, 65535)
    for value, expected in (
        (-0.5, -0.5),
        (3.2, 3.2),
        (-1e3, -18.375),
        (1e3, -18.375 + 1023 * 0.03589),
    ):
        got = msg.decode(toyota.encode("KINEMATICS", {"ACCEL_X": value}))["ACCEL_X"]
        assert got == pytest.approx(expected, abs=0.5 * sig.scale), value
    ours = (
        Codec(load_profile("vehicle_stack"))
        .messages["VS_FORCE_CMD"]
        .get_signal_by_name("FORCE_CMD")
    )
    assert signal_range(ours) == (float(ours.minimum), float(ours.maximum))


def test_lookup_rejects_frames_by_kind(codec: Codec) -> None:
    def reason(frame: can.Message) -> str:
        with pytest.raises(Rejected) as exc:
            codec.lookup(frame)
        return exc.value.reason

    ok = dict(arbitration_id=0x100, is_extended_id=False, data=bytes(8))
    assert reason(can.Message(**ok, is_error_frame=True)) == "error_frame"
    assert reason(can.Message(**ok, is_remote_frame=True)) == "remote_frame"
    assert reason(can.Message(arbitration_id=0x100, is_extended_id=True, data=bytes(8))) == (
        "unknown_id"
    )
    # the stack's own command id is not an input: it has its own reason
    assert reason(can.Message(arbitration_id=0x200, is_extended_id=False, data=bytes(8))) == (
        "stack_output"
    )
    assert reason(can.Message(arbitration_id=0x555, is_extended_id=False, data=bytes(8))) == (
        "unknown_id"
    )
    assert reason(can.Message(arbitration_id=0x100, is_extended_id=False, data=bytes(7))) == (
        "dlc_mismatch"
    )
    fd = can.Message(arbitration_id=0x100, is_extended_id=False, is_fd=True, data=bytes(12))
    assert reason(fd) == "fd_frame"


def test_rx_timeouts_from_the_dbc_cycle_times(codec: Codec) -> None:
    periods = {rx.name: rx.period_s for rx in codec.rx.values()}
    assert periods == pytest.approx(
        {"VS_WHEEL_SPEEDS": 0.02, "VS_IMU": 0.01, "VS_REF_POSITION": 0.1}
    )
    for rx in codec.rx.values():
        assert rx.counter is not None and rx.counter.modulo == 16
        assert rx.timeout_s == pytest.approx(5.0 * rx.period_s)
