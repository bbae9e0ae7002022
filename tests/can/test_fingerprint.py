"""``--profile auto`` (can/fingerprint.py): the profile picked from a log's first seconds.

The bundled drives, the real Genesis and Kona logs (../shared/data, GPL: read in place, the
tests skip without them) and the CANedge MF4 (when asammdf and the ``canedge_obd`` profile
are there); a log that no profile fits names the closest and what it misses."""

from __future__ import annotations

import importlib.util
from dataclasses import replace
from pathlib import Path

import can
import pytest

from tests.conftest import REPLAY_DIR
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.fingerprint import (
    MAX_FRAMES,
    MIN_WINDOW_S,
    Candidate,
    bundled_candidates,
    fingerprint,
)
from vehicle_stack.can.profile import PROFILE_DIR, load_profile
from vehicle_stack.errors import InputError
from vehicle_stack.io.logs import read_log

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
ELDOMINIO = DATA / "canlogs-eldominio"


def shared(*parts: str) -> Path:
    path = DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared real data not available ({path} does not exist)")
    return path


@pytest.fixture(scope="module")
def candidates() -> list[Candidate]:
    return bundled_candidates()


def test_the_stack_s_own_profile_comes_first_and_every_bundled_one_is_a_candidate(
    candidates: list[Candidate],
) -> None:
    names = [c.name for c in candidates]
    assert names[0] == "vehicle_stack"
    assert sorted(names) == sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))


@pytest.mark.parametrize("name", ["hilly-drive.blf", "paper-sim.log"])
def test_the_bundled_drives_are_the_stack_s_own_bus(candidates: list[Candidate], name: str) -> None:
    fp = fingerprint(read_log(REPLAY_DIR / name), candidates)
    assert fp.best.profile == "vehicle_stack" and fp.best.fits
    assert fp.best.explained == fp.seen == 3  # wheel speeds, IMU, reference unit
    assert fp.window_s == pytest.approx(MIN_WINDOW_S, abs=0.02)  # fits: no further
    assert fp.line().startswith("profile auto: vehicle_stack (3 of the 3 ids")
    assert not any(m.fits for m in fp.matches[1:])


@pytest.mark.parametrize("name", ["autologgenesis.log", "mphloggenesis.log", "boostloggenesis.log"])
def test_the_genesis_coupe_logs_are_closest_to_the_genesis_and_miss_its_wheel_speeds(
    candidates: list[Candidate], name: str
) -> None:
    """No profile fits (no WHL_SPD11 on that bus): the closest is hyundai_genesis, whose
    fingerprint comes from the Genesis sedan's logs, not from these."""
    fp = fingerprint(read_log(shared("canlogs-eldominio", "genesis", name)), candidates)
    best, second = fp.matches[:2]
    assert best.profile == "hyundai_genesis" and not best.fits
    assert best.missing == ("WHL_SPD11 (0x386)",)
    assert second.profile == "hyundai_kona" and best.explained > 2 * second.explained
    assert "no profile fits the log; the closest is hyundai_genesis" in fp.line()
    assert "it misses WHL_SPD11 (0x386)" in fp.line()
    assert fp.frames <= MAX_FRAMES


@pytest.mark.parametrize("name", ["runlog.trc", "turnonlog.trc", "turnonlog.log"])
def test_the_kona_logs_are_the_kona(candidates: list[Candidate], name: str) -> None:
    """Both Hyundai profiles fit (WHL_SPD11 and ESP12 are there); the Kona's fingerprint
    explains the ids, the Genesis' few (runlog.trc was not used for the fingerprint)."""
    fp = fingerprint(read_log(shared("canlogs-eldominio", "kona", name)), candidates)
    assert [m.profile for m in fp.matches if m.fits] == ["hyundai_kona", "hyundai_genesis"]
    assert fp.best.explained >= 0.9 * fp.seen > 4 * fp.matches[1].explained


def test_the_canedge_mf4_is_the_obd_profile(candidates: list[Candidate]) -> None:
    """The CANedge logger's MF4 (OBD speed on channel 1, its IMU on channel 2, which
    starts about 16 s in): the ``canedge_obd`` profile (branch canedge adds it and MF4
    reading)."""
    if importlib.util.find_spec("asammdf") is None:
        pytest.skip("asammdf is not installed: MF4 cannot be read")
    if not (PROFILE_DIR / "canedge_obd.toml").exists():
        pytest.skip("no canedge_obd profile in dbc/profiles")
    drive = shared("canedge-css", "LOG_datastore", "3BA199E2", "00000164")
    fp = fingerprint(read_log(sorted(drive.glob("*.MF4"))[0]), candidates)
    assert fp.best.profile == "canedge_obd" and fp.best.fits
    assert fp.window_s > 10.0  # it waited for the IMU channel


def _frame(t: float, arbitration_id: int, dlc: int = 8, **kw: bool) -> can.Message:
    return can.Message(timestamp=t, arbitration_id=arbitration_id, data=bytes(dlc), **kw)


def test_a_log_that_no_profile_fits_names_the_closest(candidates: list[Candidate]) -> None:
    """Ids of nothing known, and one id of the stack's own wheel speeds with the wrong
    length: no profile fits; the line says so, naming the closest and what it misses.
    Error and remote frames are left out."""
    frames = [_frame(0.01 * k, 0x7A0 + k % 3) for k in range(100)]
    frames += [
        _frame(1.0, 0x100, dlc=4),
        _frame(1.1, 0x110),
        _frame(1.2, 0x120, is_remote_frame=True),
    ]
    frames += [_frame(1.3, 0x130, is_error_frame=True)]
    fp = fingerprint(frames, candidates)
    assert fp.seen == 5 and fp.frames == len(frames)
    assert fp.best.profile == "vehicle_stack" and not fp.best.fits
    assert fp.best.missing == ("VS_WHEEL_SPEEDS (0x100)",)
    assert fp.line() == (
        "profile auto: no profile fits the log; the closest is vehicle_stack (1 of the 5 ids "
        "of the first 1.1 s are its; it misses VS_WHEEL_SPEEDS (0x100))"
    )
    assert fp.json()["fits"] is False and fp.json()["profile"] == "vehicle_stack"


def test_the_window_ends_after_a_fit_or_at_its_limits(candidates: list[Candidate]) -> None:
    own = [_frame(0.01 * k, 0x100 if k % 2 else 0x110) for k in range(3000)]  # 30 s
    assert fingerprint(own, candidates).frames == round(MIN_WINDOW_S / 0.01) + 1
    nothing = [_frame(0.001 * k, 0x7A0) for k in range(MAX_FRAMES + 10)]
    assert fingerprint(nothing, candidates).frames == MAX_FRAMES
    slow = [_frame(1.0 * k, 0x7A0) for k in range(100)]
    assert fingerprint(slow, candidates, max_window_s=12.0).window_s == 12.0


def test_a_profile_without_a_fingerprint_explains_its_dbc_and_a_bad_id_is_an_error() -> None:
    rav4 = load_profile("toyota_rav4")
    cand = Candidate.of(rav4)
    dbc = Codec(rav4).messages.values()  # every message of its DBCs (as cantools loads them)
    assert cand.known == {(m.frame_id, m.length) for m in dbc}
    assert [name for name, _ in cand.required] == ["WHEEL_SPEEDS", "KINEMATICS"]
    bad = replace(load_profile("hyundai_kona"), fingerprint={"0x3G6": 8})
    with pytest.raises(InputError, match="fingerprint id '0x3G6' is not hex"):
        Candidate.of(bad)
