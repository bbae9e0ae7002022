"""Vehicle profiles on real DBCs and real recordings (../shared/data, read in place); the
DBC repairs are in test_dbc_loader.py, the checksum schemes in test_checksums.py."""

from __future__ import annotations

import collections
from pathlib import Path

import can
import pytest

from vehicle_stack.can.codec import Codec, Rejected
from vehicle_stack.can.profile import PROFILE_DIR, load_profile
from vehicle_stack.can.rx_checks import RxChecks

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
LOGS = DATA / "canlogs-eldominio"
needs_logs = pytest.mark.skipif(
    not LOGS.is_dir(), reason=f"real CAN logs not found at {LOGS} (GPL data, read in place)"
)


def tally(profile: str, path: Path) -> collections.Counter[str]:
    codec, rx = Codec(load_profile(profile)), RxChecks()
    out: collections.Counter[str] = collections.Counter()
    for frame in can.LogReader(str(path)):
        try:
            r = codec.lookup(frame)
            values = codec.decode(r, frame.data)
            rx.check_counter(r, values)
            out[f"ok {r.name}"] += 1
        except Rejected as exc:
            out[f"{exc.reason} 0x{frame.arbitration_id:X}"] += 1
    return out


@pytest.mark.parametrize("name", sorted(p.stem for p in PROFILE_DIR.glob("*.toml")))
def test_every_bundled_profile_loads(name: str) -> None:
    codec = Codec(load_profile(name))
    assert codec.rx


@needs_logs
@pytest.mark.parametrize("log", ["turnonlog.log", "turnonlog.trc", "runlog.trc"])
def test_kona_wheel_speed_counters_and_checksums_validate_on_every_frame(log: str) -> None:
    counts = tally("hyundai_kona", LOGS / "kona" / log)
    assert counts["ok WHL_SPD11"] > 100
    assert counts["ok EMS16"] > 100
    bad = {k: v for k, v in counts.items() if not k.startswith(("ok ", "unknown_id"))}
    assert bad == {}


@needs_logs
@pytest.mark.parametrize("log", ["haltechturnon.log", "turnonwithgague.log"])
def test_forte_bench_ems16_checksums_are_reported_invalid(log: str) -> None:
    counts = tally("hyundai_genesis", LOGS / "forte" / log)
    assert counts["checksum 0x260"] > 400
    assert counts["ok EMS16"] == 0


@needs_logs
@pytest.mark.parametrize(
    "log", sorted(p.name for p in (LOGS / "genesis").glob("*.*")) if LOGS.is_dir() else []
)
def test_genesis_logs_replay_with_no_decode_errors(log: str) -> None:
    counts = tally("hyundai_genesis", LOGS / "genesis" / log)
    assert not any(k.startswith(("decode_error", "dlc_mismatch")) for k in counts)


@needs_logs
def test_genesis_sedan_stock_ecu_ems16_is_valid() -> None:
    counts = tally("hyundai_genesis", LOGS / "genesis" / "sedan" / "brakeAndPRND.log")
    assert counts["ok EMS16"] > 1000 and counts["checksum 0x260"] == 0
    # ESP12 reads raw 0 (-10.23 m/s^2, "no value") on this car at standstill: flagged
    assert counts["signal_invalid 0x220"] > 1000


@needs_logs
def test_genesis_replay_accounts_for_every_frame(capsys) -> None:
    import json

    from vehicle_stack.cli import main

    log = LOGS / "genesis" / "mphloggenesis.log"
    assert main(["replay", str(log), "--profile", "hyundai_genesis", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == out["frames_used"] + sum(out["frames_rejected"].values())
    assert out["frames"] > 5000 and "decode_error" not in out["frames_rejected"]
