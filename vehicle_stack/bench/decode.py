"""Benchmark: CAN decoding, the live path and the batch decoder, against cantools.

- live: what ``Pipeline.process`` does per frame before the estimator,
  ``Codec.receive(frame, checks)`` (frame kind, id and length, decode, CRC-8, validity
  signals, the counter check against ``RxChecks``: one generated function per message),
  on every frame of the paper-sim drive; baseline in the same repeats: cantools
  ``db.decode_message(id, data)`` (values only, no checks). Also the bare decode
  (``bit_layout.decode_frame``) against ``Message.decode``. Median and p99 of the time
  per frame over the repeats.
- batch: ``batch_decode.decode_batch`` over each id's frames of both bundled drives
  against cantools ``Message.decode`` frame by frame; every value is compared.

Usage: ``python -m vehicle_stack.bench.decode [--quick]``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from vehicle_stack.bench import benchlib
from vehicle_stack.can.batch_decode import decode_batch, frames_by_id
from vehicle_stack.can.bit_layout import decode_frame
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.dbc_loader import load_dbc
from vehicle_stack.can.profile import load_profile
from vehicle_stack.can.rx_checks import RxChecks
from vehicle_stack.io.logs import read_log


def per_frame_s(fn: Callable[[], None], n: int, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) / n)
    return out


def live(codec: Codec, frames: list[Any], repeats: int) -> dict[str, Any]:
    db = load_dbc(codec.profile.dbc_paths()[0])
    rxs = [codec.lookup(f) for f in frames]
    checks = RxChecks()
    for f in frames:  # the live path accepts every frame, with cantools' values
        _, values = codec.receive(f, checks)
        assert values == db.decode_message(f.arbitration_id, f.data)

    def stack() -> None:
        checks = RxChecks()
        for f in frames:  # as Pipeline._process
            codec.receive(f, checks)

    def cantools() -> None:
        for f in frames:
            db.decode_message(f.arbitration_id, f.data)

    def bare() -> None:
        for f, rx in zip(frames, rxs, strict=True):
            decode_frame(rx.layout, f.data)  # type: ignore[arg-type]

    def bare_cantools() -> None:
        for f, rx in zip(frames, rxs, strict=True):
            rx.dbc_message.decode(f.data, decode_choices=False)

    runs: dict[str, list[float]] = {"stack": [], "cantools": [], "bare": [], "bare_cantools": []}
    for _ in range(repeats):  # interleaved: the same machine load for all
        for name, fn in (
            ("stack", stack),
            ("cantools", cantools),
            ("bare", bare),
            ("bare_cantools", bare_cantools),
        ):
            runs[name] += per_frame_s(fn, len(frames), 1)
    out: dict[str, Any] = {"frames": len(frames), "repeats": repeats}
    for name, samples in runs.items():
        d = benchlib.dist_us(samples)
        out[name] = {**d, "frames_per_s": 1e6 / d["p50_us"]}
    return out


def batch(codec: Codec, logs: list[Any], repeats: int) -> dict[str, Any]:
    total_frames = 0
    decode_s: list[float] = []
    cantools_s = 0.0
    compared = 0
    for log in logs:
        groups = frames_by_id(read_log(log))
        for key, data in groups.items():
            msg = codec.rx[key].dbc_message
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                values = decode_batch(msg, data)
                times.append(time.perf_counter() - t0)
            decode_s.append(float(np.median(times)))
            total_frames += len(data)
            t0 = time.perf_counter()
            ref: list[Any] = [msg.decode(bytes(row), decode_choices=False) for row in data]
            cantools_s += time.perf_counter() - t0
            for name, col in values.items():
                expect = np.asarray([r[name] for r in ref])
                assert expect.dtype == col.dtype and np.array_equal(expect, col), (key, name)
                compared += len(col)
    rate = total_frames / sum(decode_s)
    return {
        "logs": [p.name for p in logs],
        "frames": total_frames,
        "values_compared": compared,
        "identical": True,
        "frames_per_s": rate,
        "cantools_frames_per_s": total_frames / cantools_s,
    }


def main() -> None:
    args = benchlib.parser(__doc__).parse_args()
    codec = Codec(load_profile("vehicle_stack"))
    frames = list(read_log(benchlib.PAPER_SIM))
    repeats = 3 if args.quick else 9
    lv = live(codec, frames[:5000] if args.quick else frames, repeats)
    logs = [benchlib.PAPER_SIM] if args.quick else [benchlib.PAPER_SIM, benchlib.HILLY]
    bt = batch(codec, logs, repeats)
    live_rate, base = lv["stack"]["frames_per_s"], lv["cantools"]["frames_per_s"]
    bare_rate, bare_base = lv["bare"]["frames_per_s"], lv["bare_cantools"]["frames_per_s"]
    rows = [
        benchlib.row(
            "live decode path (lookup + decode + checks), frames/s",
            live_rate,
            "frames/s",
            "cantools db.decode_message",
            base,
            ">= 2x",
            live_rate >= 2 * base,
            True,
        ),
        benchlib.row(
            "bare decode (shift and mask, no checks), frames/s",
            bare_rate,
            "frames/s",
            "cantools Message.decode",
            bare_base,
            "(no target)",
            None,
            True,
        ),
        benchlib.row(
            "batch decode for replay, frames/s",
            bt["frames_per_s"],
            "frames/s",
            "cantools per frame",
            bt["cantools_frames_per_s"],
            ">= 20 M frames/s, identical values",
            bt["frames_per_s"] >= 20e6 and bt["identical"],
            True,
            f"{bt['values_compared']} values identical on {', '.join(bt['logs'])}",
        ),
    ]
    benchlib.emit({"figure": "decode", "live": lv, "batch": bt, "rows": rows})


if __name__ == "__main__":
    main()
