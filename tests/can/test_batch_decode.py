"""The shift-and-mask decoders (per frame and numpy batch) give cantools' values."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from vehicle_stack.can.batch_decode import decode_batch, frames_by_id
from vehicle_stack.can.bit_layout import decode_frame, message_layout
from vehicle_stack.can.codec import Codec, _mux_base
from vehicle_stack.can.dbc_loader import load_dbc
from vehicle_stack.can.profile import load_profile
from vehicle_stack.io.logs import read_log

DATA = Path(__file__).resolve().parents[2] / "vehicle_stack" / "data"
DBCS = sorted((DATA / "dbc").rglob("*.dbc"))


def same(expected: dict, got: dict) -> bool:
    """Same signals in the same order, equal values of the same type (int or float)."""
    return list(expected.items()) == list(got.items()) and all(
        type(expected[k]) is type(got[k]) for k in expected
    )


@pytest.mark.parametrize("log", ["paper-sim.log", "hilly-drive.blf"])
def test_batch_decode_is_cantools_frame_by_frame_on_the_bundled_drives(log: str) -> None:
    codec = Codec(load_profile("vehicle_stack"))
    groups = frames_by_id(read_log(DATA / "replay" / log))
    assert sum(len(d) for d in groups.values()) > 30000
    for key, data in groups.items():
        msg = codec.rx[key].dbc_message
        got = decode_batch(msg, data)
        ref = [msg.decode(bytes(row), decode_choices=False) for row in data]
        for name, column in got.items():
            expected = np.asarray([r[name] for r in ref])
            assert column.dtype == expected.dtype, name
            assert np.array_equal(column, expected), name
        for i in range(0, len(data), 101):  # and the per-frame decoder, value and type
            assert same(ref[i], decode_frame(codec.rx[key].layout, bytes(data[i])))


def random_frames(msg, n: int, rng: random.Random) -> list[bytes]:
    return [bytes(rng.getrandbits(8) for _ in range(msg.length)) for _ in range(n)]


@pytest.mark.parametrize("dbc", DBCS, ids=[p.name for p in DBCS])
def test_every_bundled_dbc_message_random_data(dbc: Path) -> None:
    """Little and big endian, signed, scaled, offset and short messages of real DBCs."""
    rng = random.Random(dbc.name)
    fast = 0
    for msg in load_dbc(dbc).messages:
        layout = message_layout(msg)
        if msg.is_multiplexed():
            fast += _multiplexor_fields_as_cantools(msg, rng)
        if layout is None:
            continue
        fast += 1
        frames = random_frames(msg, 20, rng)
        ref = [msg.decode(f, decode_choices=False) for f in frames]
        for f, r in zip(frames, ref, strict=True):
            assert same(r, decode_frame(layout, f)), msg.name
        if msg.length <= 8:
            data = np.frombuffer(b"".join(frames), dtype=np.uint8).reshape(20, msg.length)
            for name, column in decode_batch(msg, data).items():
                assert column.tolist() == [r[name] for r in ref], (msg.name, name)
    assert fast > 0


def _multiplexor_fields_as_cantools(msg, rng: random.Random) -> int:
    """A multiplexed message's signals outside the multiplexing (what the codec reads of a
    multiplexor value the DBC does not define): cantools' values where it decodes."""
    base = _mux_base(msg)
    assert base is not None, msg.name
    mux = next(s for s in msg.signals if s.is_multiplexer)
    checked = 0
    for f in random_frames(msg, 200, rng):
        got = decode_frame(base, f)
        assert set(got) == {s.name for s in msg.signals if s.multiplexer_ids is None}
        try:
            ref = msg.decode(f, decode_choices=False)
        except Exception:  # a multiplexor value the DBC does not define
            continue
        assert got[mux.name] == ref[mux.name] and same({k: ref[k] for k in got}, got)
        checked += 1
    return int(checked > 0)


def test_messages_cantools_cannot_decode_stay_with_cantools() -> None:
    """Overlapping signals (toyota PCS_HUD): no layout, so the codec keeps cantools' error."""
    for dbc in DBCS:
        for msg in load_dbc(dbc).messages:
            try:
                msg.decode(bytes(msg.length), decode_choices=False)
            except Exception:
                assert message_layout(msg) is None, msg.name


def test_batch_decode_rejects_the_wrong_shape() -> None:
    codec = Codec(load_profile("vehicle_stack"))
    msg = next(iter(codec.rx.values())).dbc_message
    with pytest.raises(ValueError, match="expected"):
        decode_batch(msg, np.zeros((3, msg.length + 1), dtype=np.uint8))
