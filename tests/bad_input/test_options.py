"""Bad option files and config values (map, route, plan, config): exit code 2 with one line
on stderr naming the file, never a traceback."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.bad_input.helpers import PAPER, _write, assert_one_line_naming, short_log, stderr_lines
from vehicle_stack.cli import main
from vehicle_stack.errors import InputError
from vehicle_stack.io.tomlconf import from_dict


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
