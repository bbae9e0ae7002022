"""Random frames through the pipeline: nothing escapes, every frame is accounted for.

numpy draws the frames (seeded): any id (the profile's own among them), standard and
extended, DLC 0-8 and CAN FD lengths, random bytes, error and remote frames, and among the
classic frames of the profile's ids a share with a valid CRC and counter, so that random
values reach the estimator and the controller. Timestamps run at 1 kHz with late frames,
frames far behind, non-finite and huge stamps, and rare jumps far ahead.

Per frame the reason it was used or rejected is recorded, and checked against what the
frame is (an error frame is never used, a used frame has a valid CRC...). CI runs 100,000
frames; ``VEHICLE_STACK_LONG_TESTS=1`` runs the full 1,000,000.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import dataclass

import can
import cantools.database
import numpy as np
import pytest

from tests.conftest import make_pipeline
from vehicle_stack.can.checksums import vs_crc8
from vehicle_stack.can.codec import Codec
from vehicle_stack.config import Config
from vehicle_stack.messages import CommandMode
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.clock import MAX_TIMESTAMP

LONG = os.environ.get("VEHICLE_STACK_LONG_TESTS") == "1"
N_CI, N_LONG = 100_000, 1_000_000
T_BASE = 1_780_000_000.0
RX_IDS = (0x100, 0x110, 0x120)
OWN_IDS = (0x200, 0x300)
FD_LENGTHS = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64])
TIMESTAMP_REASONS = {"bad_timestamp", "timestamp_backwards", "timestamp_ahead"}


class RecordingCounter(Counter[str]):
    """The pipeline's ``rejected`` counter, remembering the last key it counted."""

    last: str = ""

    def __setitem__(self, key: str, value: int) -> None:
        self.last = key
        super().__setitem__(key, value)


@dataclass
class Frames:
    ts: np.ndarray
    ids: np.ndarray
    ext: np.ndarray
    kind: np.ndarray  # 0 classic, 1 FD, 2 error, 3 remote
    length: np.ndarray
    data: np.ndarray  # (n, 64) uint8, the first length bytes are the frame's
    crc_ok: np.ndarray  # byte 7 is the CRC of an 8-byte frame under its id

    def message(self, i: int) -> can.Message:
        k, n = int(self.kind[i]), int(self.length[i])
        return can.Message(
            timestamp=float(self.ts[i]),
            arbitration_id=int(self.ids[i]),
            is_extended_id=bool(self.ext[i]),
            is_fd=k == 1,
            is_error_frame=k == 2,
            is_remote_frame=k == 3,
            data=self.data[i, :n].tobytes(),
            dlc=n,
            check=False,
        )


def draw_frames(n: int, seed: int) -> Frames:
    rng = np.random.default_rng(seed)
    kind = rng.choice(4, size=n, p=[0.82, 0.06, 0.06, 0.06])
    ext = rng.random(n) < 0.15
    known = rng.random(n) < 0.6
    ids = np.where(ext, rng.integers(0, 1 << 29, size=n), rng.integers(0, 1 << 11, size=n)).astype(
        np.int64
    )
    ids[known] = rng.choice(np.array(RX_IDS * 3 + OWN_IDS), size=int(known.sum()))
    classic_len = np.where(rng.random(n) < 0.7, 8, rng.integers(0, 9, size=n))
    length = np.where(kind == 1, rng.choice(FD_LENGTHS, size=n), classic_len)
    length[kind == 2] = np.minimum(length[kind == 2], 8)
    data = rng.integers(0, 256, size=(n, 64), dtype=np.uint8)
    # a share of the profile's classic 8-byte frames made valid: their CRC in byte 7
    valid = (kind == 0) & ~ext & np.isin(ids, RX_IDS) & (length == 8) & (rng.random(n) < 0.5)
    for i in np.flatnonzero(valid):
        data[i, 7] = vs_crc8(int(ids[i]), data[i, :8].tobytes())
    # timestamps: 1 kHz, jitter, late frames, far-behind frames, garbage, rare far jumps
    ts = T_BASE + np.arange(n) * 1e-3 + rng.normal(0.0, 2e-4, size=n)
    u = rng.random(n)
    ts = np.where(u < 0.05, ts - rng.uniform(0.0, 0.04, size=n), ts)  # late, inside the window
    ts = np.where((u >= 0.05) & (u < 0.08), ts - rng.uniform(0.06, 5.0, size=n), ts)
    garbage = (u >= 0.08) & (u < 0.09)
    ts[garbage] = rng.choice(
        np.array([math.nan, math.inf, -math.inf, 1e12, -1e300]), size=int(garbage.sum())
    )
    far = (u >= 0.09) & (u < 0.0901)
    ts[far] = rng.uniform(-1e10, 1e10, size=int(far.sum()))
    crc_ok = np.zeros(n, dtype=bool)
    eight = length >= 8
    for i in np.flatnonzero(eight & ~ext & np.isin(ids, RX_IDS)):
        crc_ok[i] = data[i, 7] == vs_crc8(int(ids[i]), data[i, :8].tobytes())
    return Frames(ts, ids, ext, kind, length, data, crc_ok)


def check_sent(frames: list[can.Message], db: cantools.database.can.Database) -> list[tuple]:
    cmds = []
    for f in frames:
        assert f.arbitration_id in OWN_IDS and not f.is_extended_id and len(f.data) == 8
        assert math.isfinite(f.timestamp)
        data = bytes(f.data)
        assert data[7] == vs_crc8(f.arbitration_id, data)
        values = db.decode_message(f.arbitration_id, data, decode_choices=False)
        if f.arbitration_id == 0x200:
            cmds.append((values["FORCE_CMD"], CommandMode(int(values["MODE"]))))
    return cmds


def run_frames(n: int, seed: int, codec: Codec, refs: References, db) -> None:
    cfg = Config()
    pipeline = make_pipeline(cfg, codec, refs)
    pipeline.rejected = rejected = RecordingCounter()
    fr = draw_frames(n, seed)
    reasons = np.empty(n, dtype=object)
    commands: list[tuple] = []
    for i in range(n):
        used = pipeline.used
        sent = pipeline.process(fr.message(i))  # raises: the test fails
        reasons[i] = "used" if pipeline.used != used else rejected.last
        if sent:
            commands += check_sent(sent, db)
    # every frame accounted for, once
    assert pipeline.frames == n == pipeline.used + sum(pipeline.rejected.values())
    got = Counter(reasons)
    assert got == Counter({"used": pipeline.used, **pipeline.rejected})
    # the timestamp checks come first and are exact
    bad_ts = ~np.isfinite(fr.ts) | (
        np.abs(np.nan_to_num(fr.ts, nan=0.0, posinf=1e300, neginf=1e300)) > MAX_TIMESTAMP
    )
    assert np.array_equal(reasons == "bad_timestamp", bad_ts)
    ts_ok = ~np.isin(reasons, list(TIMESTAMP_REASONS))
    # frame checks, per frame kind
    for mask, allowed in (
        (fr.kind == 2, {"error_frame"}),
        ((fr.kind == 3), {"remote_frame", "error_frame"}),
        ((fr.kind <= 1) & ~np.isin(fr.ids, RX_IDS + OWN_IDS), {"unknown_id"}),
        ((fr.kind <= 1) & fr.ext, {"unknown_id"}),
        ((fr.kind <= 1) & ~fr.ext & np.isin(fr.ids, OWN_IDS), {"stack_output"}),
    ):
        assert set(reasons[mask & ts_ok]) <= allowed, (allowed, Counter(reasons[mask & ts_ok]))
    used = reasons == "used"
    assert np.all(fr.kind[used] <= 1) and not np.any(fr.ext[used])
    assert np.all(np.isin(fr.ids[used], RX_IDS)) and np.all(fr.length[used] == 8)
    assert np.all(fr.crc_ok[used])  # nothing with a bad CRC got in
    bad_crc = ts_ok & (fr.kind <= 1) & ~fr.ext & np.isin(fr.ids, RX_IDS) & (fr.length == 8)
    assert set(reasons[bad_crc & ~fr.crc_ok]) == {"checksum"}
    assert pipeline.used > n // 20  # random values did reach the estimator
    # the controller ran on them, every command within limits and rate
    p, rate = cfg.vehicle, cfg.safety.rate_limit_n_per_s * cfg.mpc.ts_s
    assert len(commands) > 100
    prev = 0.0
    for force, mode in commands:
        assert p.u_min_n - 0.5 <= force <= p.u_max_n + 0.5
        if mode == CommandMode.TRACKING:
            assert abs(force - prev) <= rate + 0.5
        prev = force


def test_100k_random_frames(codec: Codec, paper_references: References, db) -> None:
    run_frames(N_CI, 8, codec, paper_references, db)


@pytest.mark.slow
@pytest.mark.skipif(not LONG, reason="1,000,000 frames: VEHICLE_STACK_LONG_TESTS=1")
def test_1m_random_frames(codec: Codec, paper_references: References, db) -> None:
    run_frames(N_LONG, 9, codec, paper_references, db)
