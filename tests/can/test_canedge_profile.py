"""The ``canedge_obd`` profile: the OBD-II mode 01 DBC multiplexed on the PID, the logger's
GNSS/IMU DBC, the IMU's axis and sign, the GNSS track of ``map track``; on hand-made frames
and on the real CANedge drives (../shared/data/canedge-css, MIT, read in place)."""

from __future__ import annotations

import collections
import itertools
import math
from pathlib import Path

import can
import cantools
import pytest

from vehicle_stack.can.codec import Codec, Rejected
from vehicle_stack.can.gnss_track import gnss_track
from vehicle_stack.can.profile import PROFILE_DIR, load_profile
from vehicle_stack.errors import InputError
from vehicle_stack.messages import Acceleration, GnssFix, WheelSpeeds

DRIVES = (
    Path(__file__).resolve().parents[3] / "shared" / "data" / "canedge-css" / "LOG_datastore"
) / "3BA199E2"
needs_drives = pytest.mark.skipif(
    not DRIVES.is_dir(), reason=f"CANedge drives not found at {DRIVES} (MIT data, read in place)"
)
OBD = 0x7E8
KMH = 1 / 3.6


@pytest.fixture(scope="module")
def codec() -> Codec:
    return Codec(load_profile("canedge_obd"))


def obd(data: list[int], t: float = 1.0) -> can.Message:
    return can.Message(timestamp=t, arbitration_id=OBD, is_extended_id=False, data=bytes(data))


def measure(codec: Codec, frame: can.Message) -> list:
    rx = codec.lookup(frame)
    return codec.measurements(rx, frame.timestamp, codec.decode(rx, frame.data))


def test_obd_dbc_multiplexes_the_pid_with_j1979_formulas() -> None:
    db = cantools.database.load_file(str(PROFILE_DIR.parent / "canedge" / "obd2_mode01.dbc"))
    msg = db.get_message_by_name("OBD2_ECU_RESPONSE")
    assert (msg.frame_id, msg.length, msg.is_multiplexed()) == (OBD, 8, True)

    def dec(pid: int, a: int, b: int = 0) -> dict:
        n = 4 if pid in (0x0C, 0x42) else 3
        return dict(msg.decode(bytes([n, 0x41, pid, a, b, 0, 0, 0]), decode_choices=False))

    assert dec(0x0D, 87)["VehicleSpeed"] == 87  # km/h
    assert dec(0x0C, 0x1A, 0xF8)["EngineSpeed"] == (0x1A * 256 + 0xF8) / 4  # rpm
    assert dec(0x05, 64)["CoolantTemperature"] == 24  # A - 40 degC
    assert dec(0x42, 0x36, 0xB0)["ControlModuleVoltage"] == pytest.approx(14.0)
    assert dec(0x11, 255)["ThrottlePosition"] == pytest.approx(100.0)
    assert set(dec(0x0D, 1)) == {"Length", "Service", "PID", "VehicleSpeed"}


def test_vehicle_speed_pid_stands_for_all_four_wheels(codec: Codec) -> None:
    (ws,) = measure(codec, obd([3, 0x41, 0x0D, 72, 0, 0, 0, 0], t=5.0))
    assert isinstance(ws, WheelSpeeds)
    assert (ws.t, ws.fl, ws.fr, ws.rl, ws.rr) == (5.0, *[72 * KMH] * 4)


@pytest.mark.parametrize(
    "data",
    [
        [4, 0x41, 0x0C, 0x1A, 0xF8, 0, 0, 0],  # engine speed: in the DBC, not a wheel speed
        [3, 0x41, 0x05, 64, 0, 0, 0, 0],  # coolant
        [3, 0x41, 0x0E, 55, 0, 0, 0, 0],  # timing advance: a PID the DBC does not list
        [3, 0x41, 0xA6, 55, 0xAA, 0xAA, 0xAA, 0xAA],  # another unlisted one, padded 0xAA
    ],
)
def test_other_pids_are_good_frames_that_measure_nothing(codec: Codec, data: list[int]) -> None:
    assert measure(codec, obd(data)) == []


def test_a_negative_response_is_rejected_as_invalid(codec: Codec) -> None:
    with pytest.raises(Rejected) as exc:
        measure(codec, obd([3, 0x7F, 0x01, 0x12, 0, 0, 0, 0]))  # service 01 not supported
    assert exc.value.reason == "signal_invalid"


def test_a_short_obd_frame_is_a_dlc_mismatch(codec: Codec) -> None:
    with pytest.raises(Rejected) as exc:
        codec.lookup(obd([3, 0x41, 0x0D, 50]))
    assert exc.value.reason == "dlc_mismatch"


def imu_frame(codec: Codec, accel_y: float, valid: int = 1) -> can.Message:
    values = {"AccelerationX": 9.625, "AccelerationY": accel_y, "ImuValid": valid}
    data = codec.messages["gnss_imu"].encode(
        {s.name: values.get(s.name, 0.0) for s in codec.messages["gnss_imu"].signals}
    )
    return can.Message(timestamp=2.0, arbitration_id=9, is_extended_id=False, data=data)


def test_forward_acceleration_is_minus_imu_y(codec: Codec) -> None:
    (acc,) = measure(codec, imu_frame(codec, -1.25))
    assert isinstance(acc, Acceleration)
    assert acc.a_sensor == 1.25
    with pytest.raises(Rejected, match="signal_invalid"):
        measure(codec, imu_frame(codec, -1.25, valid=0))


def test_gnss_reference_is_a_fix_not_an_estimator_input(codec: Codec) -> None:
    msg = codec.messages["gnss_pos"]
    data = msg.encode(
        {"Latitude": 56.1, "Longitude": 10.2, "PositionValid": 1, "PositionAccuracy": 3}
    )
    (fix,) = measure(
        codec, can.Message(timestamp=3.0, arbitration_id=3, is_extended_id=False, data=data)
    )
    assert isinstance(fix, GnssFix)
    assert (fix.lat_deg, fix.lon_deg, fix.valid, fix.accuracy_m) == pytest.approx(
        (56.1, 10.2, True, 3.0)
    )


def test_a_multiplexed_reference_is_refused(tmp_path: Path) -> None:
    text = (PROFILE_DIR / "canedge_obd.toml").read_text()
    text = text.replace('message = "gnss_pos"', 'message = "OBD2_ECU_RESPONSE"')
    text = text.replace('latitude = "Latitude"', 'latitude = "VehicleSpeed"')
    text = text.replace('longitude = "Longitude"', 'longitude = "EngineSpeed"')
    text = text.replace('valid = "PositionValid"\n', "").replace(
        'accuracy = "PositionAccuracy"', ""
    )
    text = text.replace('dbc = ["../', f'dbc = ["{PROFILE_DIR}/../').replace(
        '"../canedge/canmod', f'"{PROFILE_DIR}/../canedge/canmod'
    )
    path = tmp_path / "mux_ref.toml"
    path.write_text(text)
    with pytest.raises(InputError, match="reference message 'OBD2_ECU_RESPONSE' is multiplexed"):
        Codec(load_profile(str(path)))


# ------------------------------------------------------------------ the GNSS track
def gnss_frames(codec: Codec, fixes: list[tuple[float, int, float, int, float]]) -> list:
    """(t, position valid, altitude, altitude valid, altitude accuracy) -> frames."""
    pos, alt = codec.messages["gnss_pos"], codec.messages["gnss_altitude"]
    out = []
    for i, (t, pv, a, av, acc) in enumerate(fixes):
        p = {"Latitude": 56.1 + i * 1e-4, "Longitude": 10.2, "PositionValid": pv}
        out.append(
            can.Message(
                timestamp=t,
                arbitration_id=3,
                is_extended_id=False,
                data=pos.encode({**p, "PositionAccuracy": 2}),
            )
        )
        a_values = {"Altitude": a, "AltitudeValid": av, "AltitudeAccuracy": acc}
        out.append(
            can.Message(
                timestamp=t + 4e-4,
                arbitration_id=4,
                is_extended_id=False,
                data=alt.encode(a_values),
            )
        )
    return out


def test_track_drops_and_counts_invalid_fixes(codec: Codec) -> None:
    fixes = [
        (0.0, 1, 100.0, 1, 2),
        (1.0, 0, -5400.0, 0, 0),  # no fix: the CANedge's -5400 m, both flags off
        (2.0, 1, 101.0, 0, 2),  # altitude flagged invalid
        (3.0, 1, 102.0, 1, 87),  # flagged valid, 87 m vertical accuracy
        (4.0, 1, 103.0, 1, 3),
    ]
    frames = gnss_frames(codec, fixes)
    frames.append(  # a position whose altitude frame was lost
        can.Message(timestamp=9.0, arbitration_id=3, is_extended_id=False, data=frames[0].data)
    )
    track = gnss_track(frames, codec, max_accuracy_m=10.0, max_altitude_accuracy_m=10.0)
    assert list(track.t_s) == [0.0, 4.0]
    assert list(track.alt_m) == pytest.approx([100.0, 103.0])
    assert track.fixes == 6
    assert dict(track.dropped) == {
        "position_invalid": 1,
        "position_accuracy": 0,
        "altitude_missing": 1,
        "altitude_invalid": 1,
        "altitude_accuracy": 1,
    }
    assert track.fixes == track.t_s.size + sum(track.dropped.values())


def test_track_needs_the_gnss_sections() -> None:
    with pytest.raises(InputError, match="needs a GNSS"):
        gnss_track([], Codec(load_profile("hyundai_genesis")), 10.0, 10.0)


# ------------------------------------------------------------------ real frames
@needs_drives
def test_real_obd_and_imu_frames_decode_with_every_frame_accounted(codec: Codec) -> None:
    """The first file of drive 1: every frame decoded or rejected by a reason; the speed
    is PID 0x0D only, in 1 km/h steps; the IMU's forward axis agrees with the OBD speed."""
    path = sorted((DRIVES / "00000164").iterdir())[0]
    counts: collections.Counter[str] = collections.Counter()
    speeds: list[tuple[float, float]] = []
    accels: list[float] = []
    frames = list(itertools.islice(can.MF4Reader(str(path)), 40_000))
    for frame in frames:
        try:
            for m in measure(codec, frame):
                counts[type(m).__name__] += 1
                if isinstance(m, WheelSpeeds):
                    speeds.append((m.t, m.fl))
                elif isinstance(m, Acceleration):
                    accels.append(m.a_sensor)
            counts["used"] += 1
        except Rejected as exc:
            counts[exc.reason] += 1
    assert counts["used"] + counts["unknown_id"] + counts["signal_invalid"] == len(frames)
    assert counts["WheelSpeeds"] > 300 and counts["Acceleration"] > 10_000
    kmh = [v / KMH for _, v in speeds]
    assert all(abs(k - round(k)) < 1e-9 for k in kmh)  # 1 km/h steps
    rate = (len(speeds) - 1) / (speeds[-1][0] - speeds[0][0])
    assert 1.5 < rate < 2.5  # about 2 Hz
    assert max(kmh) > 50
    mean_a = sum(accels) / len(accels)
    assert -0.5 < mean_a < 1.0  # forward axis: not the +9.6 m/s^2 vertical
    assert not any(math.isnan(a) for a in accels)


@pytest.mark.parametrize("name", sorted(p.stem for p in PROFILE_DIR.glob("*.toml")))
def test_input_limits_flag_the_obd_speed_only(name: str) -> None:
    limits = Codec(load_profile(name)).input_limits().as_dict()
    if name == "canedge_obd":
        assert limits == {
            "wheel_speed_rate_hz": 2.0,
            "wheel_speed_step_mps": pytest.approx(1 / 3.6),
            "accel_step_mps2": 0.125,
            "degraded": ["wheel_speed_rate", "wheel_speed_step", "accel_step"],
        }
    else:  # the paper car's bus and the others: 50-80 Hz, < 0.01 m/s, <= 0.036 m/s^2
        assert limits["degraded"] == []
