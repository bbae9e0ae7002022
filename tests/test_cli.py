"""The command line's surface: every command and its ``--help``, usage errors, ``--json``
output, bad input as exit 2 with one line, and a ``--help`` that loads no heavy library."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from vehicle_stack.cli import main

COMMANDS = ("demo", "simulate", "replay", "run", "record", "report", "map", "calibrate-bias")
COMMANDS += ("plan", "experiment", "bench", "fleet")
HEAVY = ("scipy", "matplotlib", "zenoh", "mcap", "numpy", "can", "cantools", "osqp", "tqdm")


def vehicle_stack(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """``python -m vehicle_stack ARGS`` in its own process (real stdout, stderr, exit)."""
    cmd = [sys.executable, "-m", "vehicle_stack", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=120)


def test_help_lists_every_command_in_order(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "{" + ",".join(COMMANDS) + "}" in capsys.readouterr().out


@pytest.mark.parametrize("command", [*COMMANDS[:6], "map build", *COMMANDS[7:]])
def test_every_command_has_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*command.split(), "--help"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: vehicle-stack {command} ")


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["replay"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["nope"])
    assert exc.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


def test_json_is_exactly_one_object_on_stdout(tmp_path: Path) -> None:
    out = tmp_path / "plan.csv"
    proc = vehicle_stack(
        "plan", "--route", "urban-12km", "--gamma", "10", "--out", str(out), "--json"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.endswith("\n") and proc.stdout.count("\n") == 1
    result = json.loads(proc.stdout)
    assert isinstance(result, dict) and result["out"] == str(out)


def test_without_json_the_result_is_key_value_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "plan.csv"
    assert main(["plan", "--route", "urban-12km", "--gamma", "10", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("energy_kwh: ")
    assert f"out: {out}" in lines


@pytest.mark.parametrize(
    ("line", "named"),
    [
        ("replay {tmp}/missing.log --json", "{tmp}/missing.log"),
        ("demo --log {tmp}/missing.log --out {tmp}/demo --json", "{tmp}/missing.log"),
        ("calibrate-bias {tmp}/missing.log --json", "{tmp}/missing.log"),
        ("run --interface virtual --channel x --map {tmp}/m.csv", "{tmp}/m.csv"),
        ("plan --route {tmp}/r.csv --gamma 10 --out {tmp}/p.csv", "{tmp}/r.csv"),
        ("plan --route {route} --gamma 10 --out {tmp}/p.csv", "{route}"),
        ("map build {tmp}/track.gpx --out {tmp}/m.csv", "{tmp}/track.gpx"),
        ("report {tmp}/run.mcap --out {tmp}/r.png", "{tmp}/run.mcap"),
        (
            "simulate --scenario paper-sim --out {tmp}/x.log --closed-loop --plan {tmp}/p.csv",
            "{tmp}/p.csv",
        ),
    ],
    ids=lambda v: v.split()[0] if " " in v else Path(v).name,
)
def test_bad_input_is_exit_2_and_one_line_naming_the_file(
    tmp_path: Path, line: str, named: str
) -> None:
    route = tmp_path / "route.csv"
    route.write_text("s_m,v_max_mps\nfoo,bar\n")  # not a number in line 2
    fill = {"tmp": str(tmp_path), "route": str(route)}
    proc = vehicle_stack(*(arg.format(**fill) for arg in line.split()))
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("vehicle-stack: ")
    assert named.format(**fill) in lines[0]


def test_help_imports_no_heavy_library() -> None:
    """``import vehicle_stack.cli`` and building the parser load none of the libraries the
    commands run on: those are imported when a command runs."""
    code = (
        "import json, sys\n"
        "import vehicle_stack.cli\n"
        "vehicle_stack.cli.build_parser()\n"
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(proc.stdout) == []


def test_module_and_entry_point_run_the_cli() -> None:
    proc = vehicle_stack("--help")
    assert proc.returncode == 0 and proc.stdout.startswith("usage: vehicle-stack ")
    scripts = metadata.entry_points(group="console_scripts")
    assert scripts["vehicle-stack"].value == "vehicle_stack.cli:main"
