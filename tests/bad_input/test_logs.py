"""Bad input: exit code 2 with one line on stderr naming the file, never a traceback; and
the pipeline itself never raising on any frame it may receive."""

from __future__ import annotations

import json
import logging
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import can
import cantools.database
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from tests.conftest import REPLAY_DIR, REPO, make_pipeline
from vehicle_stack.can.checksums import vs_crc8
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.cli import main
from vehicle_stack.config import Config
from vehicle_stack.errors import InputError
from vehicle_stack.io.logs import write_log
from vehicle_stack.io.tomlconf import from_dict
from vehicle_stack.planning.reference import References
from vehicle_stack.stack.pipeline import Pipeline

PAPER = REPLAY_DIR / "paper-sim.log"


def with_sidecars(tmp_path: Path, name: str, drive: str = "paper-sim") -> Path:
    """A path ``tmp_path/name`` whose stem has a bundled drive's manifest, map and route
    beside it, so the replay has all it needs but the log itself."""
    stem = name.split(".")[0]
    manifest = json.loads((REPLAY_DIR / f"{drive}.manifest.json").read_text())
    for key in ("map", "route", "truth_map"):
        dest = tmp_path / f"{stem}.{key}.csv"
        shutil.copy(REPLAY_DIR / manifest[key], dest)
        manifest[key] = dest.name
    manifest["log"] = name
    (tmp_path / f"{stem}.manifest.json").write_text(json.dumps(manifest))
    return tmp_path / name


def stderr_lines(capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture) -> list:
    """What a real run prints on stderr: the CLI's own lines plus its log records (the CLI
    logs to stderr at INFO; under pytest those records land in caplog instead)."""
    captured = capsys.readouterr()
    assert captured.out == ""
    logged = [f"{r.levelname} {r.name}: {r.getMessage()}" for r in caplog.records]
    return logged + captured.err.splitlines()


def assert_one_line_naming(lines: list, *names: str) -> None:
    text = "\n".join(lines)
    assert "Traceback" not in text
    assert len(lines) == 1, text
    assert lines[0].startswith("vehicle-stack: ")
    for name in names:
        assert name in lines[0], (name, lines[0])


@pytest.fixture(autouse=True)
def _info_logs(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="vehicle_stack")


# ------------------------------------------------------------------------------ bad logs
def test_missing_log(tmp_path: Path, capsys, caplog) -> None:
    log = tmp_path / "missing.log"
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log))
    assert "no such file" in lines[0]


def test_directory_as_log(tmp_path: Path, capsys, caplog) -> None:
    log = tmp_path / "dir.log"
    log.mkdir()
    assert main(["replay", str(log), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(log))


@pytest.mark.parametrize(
    ("name", "content", "words"),
    [
        ("x.log", b"", "empty"),
        ("x.asc", bytes(range(256)) * 20 + b"\xff\xfe\x00junk", "x.asc"),
        ("x.log", b"hello world\nthis is not a candump log\n", "x.log"),
        ("x.log", b"(1.0) vcan0 100#zz\n", "x.log"),
        ("x.blf", b"LOGG" + b"\x00" * 200, "x.blf"),
        ("x.log.gz", b"not gzip at all", "x.log.gz"),
    ],
    ids=["empty", "junk-asc", "garbage-log", "bad-hex", "bad-blf", "bad-gz"],
)
def test_unreadable_log(tmp_path: Path, capsys, caplog, name: str, content: bytes, words: str):
    log = with_sidecars(tmp_path, name)
    log.write_bytes(content)
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log), words)


def test_text_without_frames_is_no_frames(tmp_path: Path, capsys, caplog) -> None:
    """A candump file that python-can reads as zero frames (comments only) is still bad."""
    log = with_sidecars(tmp_path, "x.log")
    log.write_text("\n\n")
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log))
    assert "no frames" in lines[0]


def test_unreadable_log_without_manifest_gives_one_line(tmp_path: Path, capsys, caplog):
    log = tmp_path / "x.asc"
    log.write_bytes(bytes(range(256)) * 20)
    assert main(["replay", str(log), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(log))


def test_unknown_log_extension(tmp_path: Path, capsys, caplog) -> None:
    log = tmp_path / "x.foo"
    log.write_text("(1.0) vcan0 100#00\n")
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log))
    assert "unknown log format" in lines[0]


def test_unknown_scenario(tmp_path: Path, capsys, caplog) -> None:
    out = tmp_path / "a.log"
    assert main(["simulate", "--scenario", "nope", "--out", str(out), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), "'nope'", "paper-sim")
    assert not out.exists()


# ------------------------------------------------------------------------------ bad options
def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("option", "name", "text", "words"),
    [
        ("--map", "nan.csv", "s_m,altitude_m,grade\n0,0,0\n1,nan,0.01\n2,0,0\n", "non-finite"),
        ("--map", "dec.csv", "s_m,altitude_m,grade\n0,0,0\n2,0,0.01\n1,0,0\n", "increasing"),
        ("--map", "missing.csv", None, "not found"),
        ("--route", "route.csv", "s_m,v_max_mps\n0,10\n10,nan\n", "non-finite"),
        ("--route", "route.csv", "s_m,v_max_mps\n0,10\n-5,10\n", "increase"),
        ("--plan", "plan.csv", "s_m,v_ref_mps\n0,abc\n", "bad value"),
        ("--config", "unknown.toml", "nope = 1\n", "unknown key 'nope'"),
        ("--config", "unknown2.toml", "[mpc]\nhorizonx = 3\n", "unknown key 'horizonx'"),
        ("--config", "type.toml", '[mpc]\nhorizon = "five"\n', "horizon"),
        ("--config", "float.toml", "[safety]\nrate_limit_n_per_s = true\n", "rate_limit"),
        ("--config", "syntax.toml", "[mpc\n", "TOML"),
        ("--config", "missing.toml", None, "no such file"),
    ],
    ids=lambda v: v if isinstance(v, str) and len(v) < 16 else None,
)
def test_bad_option_file(tmp_path: Path, capsys, caplog, option, name, text, words) -> None:
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    assert main(["replay", str(PAPER), option, str(path), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(path), words)


def test_map_error_shows_plain_numbers(tmp_path: Path, capsys, caplog) -> None:
    path = _write(tmp_path / "dec.csv", "s_m,altitude_m,grade\n0,0,0\n2,0,0.01\n1,0,0\n")
    assert main(["replay", str(PAPER), "--map", str(path), "--json"]) == 2
    line = stderr_lines(capsys, caplog)[-1]
    assert "np.float64" not in line
    assert "1.0 after 2.0" in line


def test_unknown_profile(capsys, caplog) -> None:
    assert main(["replay", str(PAPER), "--profile", "nonexistent", "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, "'nonexistent'", "vehicle_stack")


def test_profile_file_with_unknown_key(tmp_path: Path, capsys, caplog) -> None:
    src = (REPLAY_DIR.parent / "dbc" / "profiles" / "vehicle_stack.toml").read_text()
    path = _write(tmp_path / "car.toml", src.replace("[wheel_speeds]\n", "[wheel_speeds]\nx = 1\n"))
    assert main(["replay", str(PAPER), "--profile", str(path), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(path), "'x'")


def test_usage_errors_exit_2(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["replay"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["nope"])
    assert exc.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


def short_log(tmp_path: Path, n: int = 1000, name: str = "x.log") -> Path:
    """The first n frames of the bundled paper-sim drive, with its manifest, map, route."""
    log = with_sidecars(tmp_path, name)
    lines = PAPER.read_text().splitlines(keepends=True)[:n]
    log.write_text("".join(lines))
    return log


def test_bad_record_names_its_number_and_skip_bad_keeps_the_good_frames(
    tmp_path: Path, capsys, caplog
) -> None:
    log = short_log(tmp_path)
    with log.open("a") as f:
        f.write("this line is no frame\n")
        f.write(PAPER.read_text().splitlines(keepends=True)[1000])
    assert main(["replay", str(log), "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, str(log), "record 1001")
    assert main(["replay", str(log), "--json", "--skip-bad"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["frames"] == r["frames_used"] == 1001  # the frame after the bad line too
    assert r["records_skipped"] == 1
    assert r["skipped_records"][0]["line"] == 1001


def test_truncated_gzip_log(tmp_path: Path, capsys, caplog) -> None:
    import gzip

    log = with_sidecars(tmp_path, "x.log.gz")
    log.write_bytes(gzip.compress(PAPER.read_bytes()[:200_000])[:20_000])
    assert main(["replay", str(log), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(log), "record")
    assert main(["replay", str(log), "--json", "--skip-bad"]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] > 100


MF4_BUG = (
    "BUG: logs.write_log catches ImportError and OSError only, but python-can's MF4Writer "
    "raises NotImplementedError when asammdf is missing, so `simulate --out x.mf4` and "
    "`replay --out-log x.mf4` (.mf4 is in LOG_SUFFIXES) end in a traceback, exit code 1"
)


def _skip_if_asammdf() -> None:
    import importlib.util

    if importlib.util.find_spec("asammdf") is not None:
        pytest.skip("asammdf is installed: .mf4 is supported here")


def test_write_mf4_without_asammdf_is_an_input_error(tmp_path: Path) -> None:
    _skip_if_asammdf()
    frame = can.Message(timestamp=1.0, arbitration_id=0x200, is_extended_id=False, data=bytes(8))
    with pytest.raises(InputError, match=r"x\.mf4"):
        write_log(tmp_path / "x.mf4", [frame])


def test_replay_out_log_mf4_without_asammdf(tmp_path: Path, capsys, caplog) -> None:
    _skip_if_asammdf()
    log = short_log(tmp_path, 300)
    out = tmp_path / "out.mf4"
    assert main(["replay", str(log), "--out-log", str(out), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(out))


def test_read_mf4_without_asammdf_is_an_input_error(tmp_path: Path, capsys, caplog) -> None:
    _skip_if_asammdf()
    log = with_sidecars(tmp_path, "x.mf4")
    log.write_bytes(b"MDF     4.10    ")
    assert main(["replay", str(log), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(log))


# ------------------------------------------------------------------------------ profiles
def profile_with(tmp_path: Path, old: str, new: str) -> Path:
    """The bundled profile with one line changed, its DBC path made absolute."""
    text = (REPO / "dbc" / "profiles" / "vehicle_stack.toml").read_text()
    assert old in text
    text = text.replace(
        '"../vehicle_stack.dbc"', json.dumps(str(REPO / "dbc" / "vehicle_stack.dbc"))
    )
    path = tmp_path / "car.toml"
    path.write_text(text.replace(old, new))
    return path


def test_profile_copy_is_valid(tmp_path: Path) -> None:
    path = profile_with(tmp_path, 'name = "vehicle_stack"', 'name = "car"')
    codec = Codec(load_profile(str(path)))
    assert codec.profile.name == "car"
    assert len(codec.rx) == 3


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ('fl = "WHEEL_SPEED_FL"', 'fl = "WHEEL_SPEED_FLX"'),
        ('signal = "ACCEL_LONG"', 'signal = "ACCEL_LONGX"'),
        ('distance = "REF_DISTANCE"', 'distance = "REF_DISTANCEX"'),
    ],
    ids=["wheel", "accel", "reference"],
)
def test_profile_with_unknown_input_signal(tmp_path: Path, capsys, caplog, old, new) -> None:
    path = profile_with(tmp_path, old, new)
    assert main(["replay", str(PAPER), "--profile", str(path), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(path))


@pytest.mark.parametrize(
    ("old", "new"),
    [('force = "FORCE_CMD"', 'force = "FORCE_CMDX"'), ('s_est = "S_EST"', 's_est = "S_ESTX"')],
    ids=["command", "status"],
)
def test_profile_with_unknown_output_signal(tmp_path: Path, old: str, new: str) -> None:
    path = profile_with(tmp_path, old, new)
    with pytest.raises(InputError, match="X'"):
        Codec(load_profile(str(path)))


def test_encode_sends_the_values_given(codec: Codec) -> None:
    """What the command path relies on: a value given for a real signal is sent."""
    rx = codec._rx_message("VS_FORCE_CMD", ())
    decoded = codec.decode(rx, codec.encode("VS_FORCE_CMD", {"FORCE_CMD": 1234.5, "MODE": 1}))
    assert (decoded["FORCE_CMD"], decoded["MODE"]) == (1234.5, 1)


# ------------------------------------------------------------------------------ config values
@pytest.mark.parametrize(
    "text",
    ["[mpc]\nhorizon = 0\n", "[mpc]\nts_s = nan\n", "[vehicle]\nmass_kg = 0\n"],
    ids=["horizon-0", "ts-nan", "mass-0"],
)
def test_config_value_out_of_range(tmp_path: Path, capsys, caplog, text: str) -> None:
    path = _write(tmp_path / "bad.toml", text)
    log = short_log(tmp_path, 300)
    assert main(["replay", str(log), "--config", str(path), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(path))


@pytest.mark.parametrize("value", [[1.0], [1.0, 2.0, 3.0]])
def test_toml_fixed_tuple_length_is_checked(value: list) -> None:
    with pytest.raises(InputError, match="pair"):
        from_dict(_Pair, {"pair": value}, "x.toml")


def test_toml_fixed_tuple_of_the_right_length() -> None:
    assert from_dict(_Pair, {"pair": [1, 2.5]}, "x.toml") == _Pair((1.0, 2.5))
    with pytest.raises(InputError, match=r"x\.toml\.pair\[1\]: expected a number"):
        from_dict(_Pair, {"pair": [1.0, "b"]}, "x.toml")


@dataclass(frozen=True)
class _Pair:
    pair: tuple[float, float] = (0.0, 0.0)


# ------------------------------------------------------------------------------ the pipeline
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
