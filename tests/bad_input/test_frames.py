"""Any frame the pipeline may receive: it never raises, every frame is used or rejected with
a reason, and what it sends is well formed."""

from __future__ import annotations

import math

import can
import cantools.database
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from tests.conftest import make_pipeline
from vehicle_stack.can.checksums import vs_crc8
from vehicle_stack.can.codec import Codec
from vehicle_stack.config import Config
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.pipeline import Pipeline

KNOWN_IDS = (0x100, 0x110, 0x120, 0x200, 0x300)
RX_NAMES = ("VS_WHEEL_SPEEDS", "VS_IMU", "VS_REF_POSITION")
T_BASE = 1_780_000_000.0

_plausible = st.floats(T_BASE, T_BASE + 30.0)  # a clock where the controller runs
timestamps = st.one_of(
    _plausible,
    _plausible,
    _plausible,
    st.floats(-1e12, 1e12, allow_nan=False, allow_infinity=False),
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0]),
)


@st.composite
def junk_frames(draw: st.DrawFn) -> can.Message:
    ext = draw(st.booleans())
    fid = draw(
        st.one_of(st.sampled_from(KNOWN_IDS), st.integers(0, (1 << (29 if ext else 11)) - 1))
    )
    kind = draw(st.sampled_from(["classic", "classic", "fd", "error", "remote"]))
    if kind == "fd":
        data = draw(st.binary(min_size=12, max_size=64))
    else:
        data = draw(st.binary(min_size=0, max_size=8))
    return can.Message(
        timestamp=draw(timestamps),
        arbitration_id=fid,
        is_extended_id=ext,
        is_fd=kind == "fd",
        is_error_frame=kind == "error",
        is_remote_frame=kind == "remote",
        data=data,
        dlc=len(data),
    )


def valid_frames(codec: Codec) -> st.SearchStrategy[can.Message]:
    """Well-formed frames of the stack's inputs (random values, counters and times)."""

    @st.composite
    def build(draw: st.DrawFn) -> can.Message:
        name = draw(st.sampled_from(RX_NAMES))
        msg = codec.messages[name]
        values = {
            s.name: draw(st.floats(float(s.minimum), float(s.maximum)))
            for s in msg.signals
            if s.name not in ("COUNTER", "CHECKSUM")
        }
        return codec.frame(name, values, draw(st.integers(0, 15)), draw(timestamps))

    return build()


def check_sent(frames: list[can.Message], db: cantools.database.can.Database) -> None:
    for f in frames:
        assert f.arbitration_id in (0x200, 0x300)
        assert not f.is_extended_id
        assert len(f.data) == 8
        assert math.isfinite(f.timestamp)
        data = bytes(f.data)
        values = db.decode_message(f.arbitration_id, data, decode_choices=False)
        assert data[7] == vs_crc8(f.arbitration_id, data)
        if f.arbitration_id == 0x200:
            assert abs(values["FORCE_CMD"]) <= 3000.0
            assert values["MODE"] in (1, 2, 3, 4)


def accounted(p: Pipeline) -> bool:
    return p.frames == p.used + sum(p.rejected.values())


@settings(max_examples=300)
@given(data=st.data())
def test_pipeline_never_raises_on_any_frame(
    data: st.DataObject, codec: Codec, paper_references: References, db
) -> None:
    pipeline = make_pipeline(Config(), codec, paper_references)
    frames = data.draw(
        st.lists(
            st.one_of(junk_frames(), valid_frames(codec), valid_frames(codec)),
            min_size=1,
            max_size=40,
        )
    )
    commands = 0
    for n, frame in enumerate(frames, start=1):
        sent = pipeline.process(frame)
        check_sent(sent, db)
        commands += sum(f.arbitration_id == 0x200 for f in sent)
        assert pipeline.frames == n
        assert accounted(pipeline)
    event(f"frames used: {'some' if pipeline.used else 'none'}")
    event(f"commands sent: {'some' if commands else 'none'}")
    assert set(pipeline.rejected) <= {
        "error_frame",
        "remote_frame",
        "unknown_id",
        "stack_output",
        "fd_frame",
        "dlc_mismatch",
        "decode_error",
        "checksum",
        "counter_repeat",
        "non_finite",
        "bad_timestamp",
        "timestamp_backwards",
        "timestamp_ahead",
    }


def test_pipeline_runs_the_controller_on_good_frames(
    codec: Codec, paper_references: References, db
) -> None:
    """The pipeline path the property test relies on: good inputs give commands."""
    pipeline = make_pipeline(Config(), codec, paper_references)
    sent: list[can.Message] = []
    for k in range(200):  # 2 s: 100 Hz IMU, 50 Hz wheels
        t = T_BASE + 0.01 * k
        sent += pipeline.process(codec.frame("VS_IMU", {"ACCEL_LONG": 0.1}, k, t))
        if k % 2 == 0:
            w = {f"WHEEL_SPEED_{x}": 5.0 for x in ("FL", "FR", "RL", "RR")}
            sent += pipeline.process(codec.frame("VS_WHEEL_SPEEDS", w, k // 2, t + 0.003))
    check_sent(sent, db)
    assert pipeline.rejected == {}
    assert pipeline.used == pipeline.frames == 300
    assert sum(f.arbitration_id == 0x200 for f in sent) == pytest.approx(10, abs=1)
    assert sum(f.arbitration_id == 0x300 for f in sent) == 2


def test_pipeline_rejection_reasons(codec: Codec, paper_references: References) -> None:
    pipeline = make_pipeline(Config(), codec, paper_references)
    good = codec.frame("VS_IMU", {"ACCEL_LONG": 0.0}, 0, T_BASE + 1.0)
    pipeline.process(good)
    pipeline.process(codec.frame("VS_IMU", {"ACCEL_LONG": 0.0}, 0, T_BASE + 1.01))
    pipeline.process(codec.frame("VS_IMU", {"ACCEL_LONG": 0.0}, 1, T_BASE + 0.5))
    nan = codec.frame("VS_IMU", {}, 2, T_BASE)
    nan.timestamp = math.nan
    pipeline.process(nan)
    bad = codec.frame("VS_IMU", {}, 2, T_BASE + 1.02)
    bad.data[0] ^= 0x01
    pipeline.process(bad)
    pipeline.process(can.Message(timestamp=T_BASE + 1.03, arbitration_id=0x7FF, data=b"\x00"))
    pipeline.process(
        can.Message(timestamp=T_BASE + 1.04, arbitration_id=0x110, is_extended_id=False, data=b"")
    )
    assert pipeline.used == 1
    assert pipeline.rejected == {
        "counter_repeat": 1,
        "timestamp_backwards": 1,
        "bad_timestamp": 1,
        "checksum": 1,
        "unknown_id": 1,
        "dlc_mismatch": 1,
    }
    assert accounted(pipeline)


@pytest.mark.parametrize("huge", [1e303, -1e303, 1.7e308])
def test_pipeline_huge_finite_timestamp_is_rejected(
    huge: float, codec: Codec, paper_references: References
) -> None:
    pipeline = make_pipeline(Config(), codec, paper_references)
    pipeline.process(codec.frame("VS_IMU", {}, 0, T_BASE))
    pipeline.process(codec.frame("VS_IMU", {}, 1, huge))
    assert accounted(pipeline)
