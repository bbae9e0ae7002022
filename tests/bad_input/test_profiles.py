"""Bad vehicle profiles: a wrong name, unknown keys or signals: exit code 2 with one line on
stderr naming the file (or an InputError), never a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.bad_input.helpers import PAPER, _write, assert_one_line_naming, stderr_lines
from tests.conftest import REPLAY_DIR, REPO
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.cli import main
from vehicle_stack.errors import InputError


def test_unknown_profile(capsys, caplog) -> None:
    assert main(["replay", str(PAPER), "--profile", "nonexistent", "--json"]) == 2
    lines = stderr_lines(capsys, caplog)
    assert_one_line_naming(lines, "'nonexistent'", "vehicle_stack")


def test_profile_file_with_unknown_key(tmp_path: Path, capsys, caplog) -> None:
    src = (REPLAY_DIR.parent / "dbc" / "profiles" / "vehicle_stack.toml").read_text()
    path = _write(tmp_path / "car.toml", src.replace("[wheel_speeds]\n", "[wheel_speeds]\nx = 1\n"))
    assert main(["replay", str(PAPER), "--profile", str(path), "--json"]) == 2
    assert_one_line_naming(stderr_lines(capsys, caplog), str(path), "'x'")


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
