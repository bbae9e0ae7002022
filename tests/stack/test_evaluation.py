"""The evaluation against the reference unit on its own (``stack/evaluation.py``)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import PROFILE_DIR, load_profile
from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.estimation.estimator import Estimator
from vehicle_stack.estimation.estimator_config import EstimatorConfig
from vehicle_stack.io.reference_files import ReferenceConfig, ReferenceTrack
from vehicle_stack.maps.builder import map_from_track
from vehicle_stack.maps.projection import MapProjection
from vehicle_stack.messages import GnssFix, ReferencePosition
from vehicle_stack.stack.clock import FrameClock
from vehicle_stack.stack.evaluation import (
    BUS,
    PositionErrors,
    Reference,
    ReferenceOptions,
    add_reference,
)


def test_running_summary_rmse_final_max_and_two_sigma() -> None:
    errors = PositionErrors()
    assert errors.summary() == {}
    for e, var in [(1.0, 1.0), (-3.0, 1.0), (2.0, math.nan)]:
        errors.add(e, var)
    assert errors.summary() == {
        "rmse_m": pytest.approx(math.sqrt(14.0 / 3.0)),
        "final_error_m": 2.0,
        "max_error_m": 3.0,
        "within_2sigma": 0.5,  # of the two with a variance, |1| <= 2, |-3| > 2
        "n": 3,
    }
    assert list(errors.errors) == [1.0, -3.0, 2.0]
    no_sigma = PositionErrors()
    no_sigma.add(-0.5)
    assert no_sigma.summary() == {
        "rmse_m": 0.5,
        "final_error_m": 0.5,
        "max_error_m": 0.5,
        "n": 1,
    }


def test_a_bounded_history_keeps_the_last_samples_and_the_same_summary() -> None:
    full, bounded = PositionErrors(), PositionErrors(history=3)
    for k in range(10):
        for errors in (full, bounded):
            errors.add(0.1 * k - 0.4, 0.04)
    assert list(bounded.errors) == list(full.errors)[-3:]
    assert bounded.summary() == full.summary()


def test_reference_frames_count_once_dead_reckoning_has_a_speed() -> None:
    est = Estimator(EstimatorConfig(kind="dead_reckoning"), None, 100.0, 50.0)
    dr, ekf = PositionErrors(), PositionErrors()
    add_reference(est, ReferencePosition(0.0, 0.0, 0.0), dr, ekf)
    assert dr.summary() == {}  # no wheel speed yet
    est.on_wheel_speed(0.0, 10.0)
    est.on_wheel_speed(0.02, 10.0)
    add_reference(est, ReferencePosition(0.1, 5.0, 10.0, valid=False), dr, ekf)
    assert dr.summary() == {}  # an invalid reference is no sample
    add_reference(est, ReferencePosition(0.1, 0.5, 10.0), dr, ekf)
    assert list(dr.errors) == [pytest.approx(est.dead_reckoning.position_at(0.1) - 0.5)]
    assert ekf.summary() == {}  # no map: dead reckoning only


# -- Reference: --reference TRACK|bus ---------------------------------------------------
T0 = 1_627_274_455.0  # the log's first frame (epoch seconds, as a real logger stamps)


def clock_at(now: float) -> FrameClock:
    clock = FrameClock()
    clock.seconds(T0)
    clock.advance(now)
    return clock


def s_track(t: list[float], s: list[float]) -> ReferenceTrack:
    return ReferenceTrack("ref.csv", np.array(t), s_m=np.array(s))


def test_file_fixes_come_due_on_the_log_s_clock_shifted_by_the_offset() -> None:
    track = s_track(
        [T0 - 1.0, T0 + 0.5, T0 + 1.0, T0 + 1.0, T0 + 2.5, T0 + 99.0], [0, 1, 2, 3, 4, 5]
    )
    ref = Reference(ReferenceOptions("ref.csv", offset_s=0.5), ReferenceConfig(), track)
    assert [m.t for m in ref.due(clock_at(1.0))] == [1.0]  # T0 - 0.5: before the log
    due = ref.due(clock_at(2.0))
    assert [(m.t, m.s_m) for m in due] == [(1.5, 2.0), (1.5, 3.0)]
    assert ref.due(clock_at(2.0)) == []  # each fix once
    assert [m.t for m in ref.due(clock_at(3.0))] == [3.0]
    summary = ref.summary()
    assert summary["fixes"] == 6 and summary["used"] == 4
    assert summary["dropped"] == {"outside_log": 2}  # one before, one after the log
    assert summary["offset_s"] == 0.5


def test_the_estimator_starts_at_the_first_valid_fix_unless_start_s_is_given() -> None:
    track = s_track([T0 + 1.0, T0 + 2.0, T0 + 3.0], [math.nan, 120.0, 125.0])
    ref = Reference(ReferenceOptions("ref.csv"), ReferenceConfig(), track)
    first, second = ref.due(clock_at(3.0))
    assert ref.starts_at(first) and not ref.starts_at(second)
    assert ref.summary()["dropped"] == {"invalid": 1}
    assert (ref.summary()["start_s"], ref.summary()["start_t_s"]) == (120.0, 2.0)
    assert ref.configure(Config()) == Config()  # s0 comes with the first fix
    given = Reference(ReferenceOptions("ref.csv", start_s=40.0), ReferenceConfig(), track)
    assert not any(given.starts_at(m) for m in given.due(clock_at(3.0)))
    assert given.configure(Config()).estimator.s0_m == 40.0
    assert given.summary()["start"] == "start_s" and given.summary()["start_t_s"] == 0.0


def test_a_file_that_misses_the_log_is_an_input_error_naming_it() -> None:
    ref = Reference(ReferenceOptions("ref.csv"), ReferenceConfig(), s_track([1.0, 2.0], [0, 1]))
    clock = clock_at(60.0)
    ref.due(clock)
    with pytest.raises(InputError, match=r"^ref\.csv: no overlap with the log \(reference 1\.000"):
        ref.check_overlap(clock)
    late = Reference(ReferenceOptions("ref.csv"), ReferenceConfig(), s_track([T0 + 61.0], [0]))
    late.due(clock)
    with pytest.raises(InputError, match="no overlap with the log"):
        late.check_overlap(clock)
    inside = Reference(ReferenceOptions("ref.csv"), ReferenceConfig(), s_track([T0 + 1.0], [0]))
    inside.due(clock)
    inside.check_overlap(clock)


def test_bus_gnss_fixes_are_gated_projected_and_counted() -> None:
    # a straight road due east along the parallel (lat 56.1), 1 km, 5 m samples
    lon = 10.2 + np.arange(201) * 5.0 / (111_320.0 * math.cos(math.radians(56.1)))
    proj = MapProjection(np.arange(201) * 5.0, np.full(201, 56.1), lon)
    ref = Reference(ReferenceOptions(BUS, offset_s=0.2), ReferenceConfig(), projection=proj)
    ref.push(GnssFix(1.0, 56.1, float(lon[20]), valid=False, accuracy_m=1.0))
    ref.push(GnssFix(1.1, 56.1, float(lon[20]), accuracy_m=87.0))  # flagged valid, 87 m
    ref.push(GnssFix(1.2, 56.1 + 0.0009, float(lon[20])))  # 100 m north: off the map
    ref.push(GnssFix(1.25, 56.1, 2 * float(lon[0]) - float(lon[4])))  # 20 m before its start
    ref.push(GnssFix(1.3, 56.1 + 0.0001, float(lon[40]), accuracy_m=2.0))  # 11 m north
    ref.push(ReferencePosition(1.4, math.nan, math.nan))  # no position
    ref.push(GnssFix(9.0, 56.1, float(lon[90])))  # due after the log's end
    assert ref.due(clock_at(1.4)) == []  # the offset: none due before 1.5
    (m,) = ref.due(clock_at(1.6))
    assert m.t == pytest.approx(1.5) and m.s_m == pytest.approx(200.0, abs=0.5)
    summary = ref.summary()
    assert summary["dropped"] == {"accuracy": 1, "invalid": 2, "off_map": 2, "outside_log": 1}
    assert summary["fixes"] == 7 and summary["used"] == 1
    assert summary["cross_track_m"]["max"] == pytest.approx(11.1, abs=0.1)
    file_ref = Reference(ReferenceOptions("ref.csv"), ReferenceConfig(), s_track([T0], [0]))
    file_ref.push(GnssFix(0.0, 56.1, 10.2))  # the file is the reference: the bus is ignored
    assert file_ref.fixes == 1


# -- real data: the CANedge logger's GNSS on the bus (../shared/data/canedge-css) ----------
CANEDGE = Path(__file__).resolve().parents[3] / "shared" / "data" / "canedge-css"
FIRST_FILE = CANEDGE / "LOG_datastore" / "3BA199E2" / "00000164" / "00000001-60FE3F04.MF4"

GNSS_PROFILE = """name = "canedge_gnss"
dbc = ["gnss.dbc"]
[wheel_speeds]
message = "gnss_speed"
fl = "Speed"
fr = "Speed"
rl = "Speed"
rr = "Speed"
[acceleration]
message = "gnss_imu"
signal = "AccelerationY"
[reference]
message = "gnss_pos"
latitude = "Latitude"
longitude = "Longitude"
valid = "PositionValid"
accuracy = "PositionAccuracy"
"""


def gnss_dbc(out: Path) -> None:
    """The logger's DBC, its messages 1-9 only (ids 17-25 repeat their names)."""
    lines, kept, skip = (CANEDGE / "dbc" / "gnss.dbc").read_text().splitlines(), [], False
    for line in lines:
        found = re.match(r"BO_ (\d+) ", line)
        if found:
            skip = 17 <= int(found.group(1)) <= 25
        elif not line.strip():
            skip = False
        if not skip and not re.match(r"(CM_|BA_|VAL_) (BO_ |SG_ )?(1[7-9]|2[0-5]) ", line):
            kept.append(line)
    out.write_text("\n".join(kept) + "\n")


@pytest.mark.skipif(not FIRST_FILE.exists(), reason="../shared/data/canedge-css is absent")
def test_the_canedge_gnss_on_the_bus_is_gated_and_projected(tmp_path: Path) -> None:
    pytest.importorskip("asammdf", reason="MF4 needs asammdf")
    import can

    gnss_dbc(tmp_path / "gnss.dbc")
    (tmp_path / "gnss.toml").write_text(GNSS_PROFILE)
    codec = Codec(load_profile(str(tmp_path / "gnss.toml")))
    clock = FrameClock()
    fixes: list[GnssFix] = []
    for frame in can.MF4Reader(str(FIRST_FILE)):
        t = clock.seconds(frame.timestamp)
        if frame.channel == 2 and frame.arbitration_id == 3:
            rx = codec.lookup(frame)
            (fix,) = codec.measurements(rx, t, codec.decode(rx, frame.data))
            assert isinstance(fix, GnssFix)
            fixes.append(fix)
    good = [f for f in fixes if f.valid and f.accuracy_m <= 10.0]
    assert len(fixes) > 400 and 300 < len(good) < len(fixes)
    assert all(abs(f.lat_deg - 56.1) < 0.2 and abs(f.lon_deg - 10.2) < 0.3 for f in good)
    gm, _ = map_from_track(
        [f.lat_deg for f in good], [f.lon_deg for f in good], [100.0] * len(good)
    )
    assert gm.lat_deg is not None and gm.lon_deg is not None
    ref = Reference(
        ReferenceOptions(BUS),
        ReferenceConfig(),
        projection=MapProjection(gm.s_m, gm.lat_deg, gm.lon_deg),
    )
    for fix in fixes:
        ref.push(fix)
    clock.advance(fixes[-1].t)
    kept = ref.due(clock)
    summary = ref.summary()
    # every good fix lies on its own map, but for the last metres: the map's 5 m grid
    # ends up to a step short of the track (past its end: off the map)
    assert summary["used"] == len(kept) >= len(good) - 2
    assert summary["dropped"].get("off_map", 0) == len(good) - len(kept)
    assert summary["dropped"]["invalid"] > 0 and summary["dropped"]["accuracy"] > 0
    assert summary["cross_track_m"]["rms"] < 1.0
    s = np.array([m.s_m for m in kept])
    assert s[-1] == pytest.approx(gm.s_max, abs=20.0)  # a fix a second, a step of grid
    assert np.all(np.diff(s) > -5.0)  # along the road: no jumps back


@pytest.mark.parametrize(
    ("section", "problem"),
    [
        ('message = "VS_REF_POSITION"', "name either distance or latitude and longitude"),
        ('message = "VS_REF_POSITION"\nlatitude = "REF_DISTANCE"', "go together"),
        (
            'message = "VS_REF_POSITION"\ndistance = "REF_DISTANCE"\nlatitude = "REF_SPEED"\n'
            'longitude = "REF_SPEED"',
            "name either distance or latitude",
        ),
        (
            'message = "VS_REF_POSITION"\nlatitude = "LAT"\nlongitude = "REF_SPEED"',
            "no signal 'LAT'",
        ),
    ],
)
def test_a_profile_s_reference_names_distance_or_latitude_and_longitude(
    tmp_path: Path, section: str, problem: str
) -> None:
    text = (PROFILE_DIR / "vehicle_stack.toml").read_text()
    head, rest = text.split("[reference]\n")
    tail = rest[rest.index("\n[") :]
    path = tmp_path / "p.toml"
    dbc = PROFILE_DIR.parent / "vehicle_stack.dbc"
    path.write_text(
        head.replace('"../vehicle_stack.dbc"', f'"{dbc}"') + f"[reference]\n{section}\n{tail}"
    )
    with pytest.raises(InputError, match=re.escape(problem)):
        Codec(load_profile(str(path)))
