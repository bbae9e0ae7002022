"""Vehicle profiles on real DBCs and real recordings (../shared/data, read in place)."""

from __future__ import annotations

import collections
import logging
from pathlib import Path

import can
import pytest

from vehicle_stack.can.checksums import hyundai_nibble, toyota_sum
from vehicle_stack.can.codec import Codec, Rejected
from vehicle_stack.can.dbc_loader import load_dbc, repair_dbc_text
from vehicle_stack.can.profile import PROFILE_DIR, load_profile
from vehicle_stack.can.rx_checks import RxChecks
from vehicle_stack.errors import InputError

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


def test_hyundai_dbc_is_repaired_and_each_repair_logged(caplog) -> None:
    path = PROFILE_DIR.parent / "opendbc" / "hyundai_can_generated.dbc"
    with caplog.at_level(logging.INFO, logger="vehicle_stack.can.dbc_loader"):
        db = load_dbc(path)
    assert db.get_message_by_name("WHL_SPD11").frame_id == 0x386
    notes = [r.getMessage() for r in caplog.records]
    assert any(":1659: message comment without BO_" in n for n in notes)


def test_repairs_of_the_other_opendbc_quirks() -> None:
    text = (
        'BO_ 13274 HUD: 8 XXX\n SG_ A : 0|8@1+ (.25,0) [0|1] "" XXX\n'
        'CM_ SG_ 304 "comment without a signal";\nVAL_ 13274 NOPE 0 "x" ;\n'
    )
    fixed, notes = repair_dbc_text(text, "x.dbc")
    assert f"BO_ {13274 | 0x80000000} HUD" in fixed
    assert "(0.25,0)" in fixed and "CM_ SG_" not in fixed and "VAL_" not in fixed
    assert len(notes) == 4


def test_unrepairable_dbc_names_the_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.dbc"
    bad.write_text('VERSION ""\n\nBO_ 100 M: 8 X\n SG_ A : zero|8@1+ (1,0) [0|1] "" X\n')
    with pytest.raises(InputError, match=r"bad\.dbc.*line 4"):
        load_dbc(bad)


def test_checksum_schemes_by_hand() -> None:
    # Toyota: length + id bytes + data but the last
    data = bytes([1, 2, 3, 4, 5, 6, 7, 0])
    assert toyota_sum(0xB4, data, b"", b"") == (8 + 0xB4 + 28) & 0xFF
    # Hyundai nibble sum, checksum nibble (low nibble of byte 7) zeroed first
    mask = bytes(7) + b"\x0f"
    d = bytes([0x12, 0, 0, 0, 0, 0, 0, 0x3A])  # nibbles 1 + 2 + 3 (A masked) = 6
    assert hyundai_nibble(0x260, d, mask, b"") == 10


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
