"""The command line's surface: every command and its ``--help``, usage errors, ``--json``
output, bad input as exit 2 with one line, and a ``--help`` that loads no heavy library."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from vehicle_stack.cli import main

# the contract written out, not imported from vehicle_stack.cli: a command renamed or gone
# must fail here
COMMANDS = (
    "demo",
    "simulate",
    "replay",
    "run",
    "play",
    "vehicle",
    "record",
    "report",
    "map",
    "calibrate-bias",
    "plan",
    "experiment",
    "bench",
    "fleet",
)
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


@pytest.mark.parametrize("command", ["map build" if c == "map" else c for c in COMMANDS])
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


# ---------------------------------------------------------------------- issue 17, point 7
def test_version_is_the_package_metadata(capsys: pytest.CaptureFixture[str]) -> None:
    import vehicle_stack as pkg

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"vehicle-stack {pkg.__version__}\n"
    assert pkg.__version__ == metadata.version("vehicle-stack")


def test_help_texts_are_there_and_plain(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    top = capsys.readouterr().out
    assert "``" not in top and ":mod:" not in top
    with pytest.raises(SystemExit):
        main(["replay", "--help"])
    replay = capsys.readouterr().out
    assert "MessageSync" not in replay
    assert "LOG  " in replay and "the CAN log" in replay
    assert "--json  " in replay.replace("\n", " ") or "print exactly one JSON" in replay
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    simulate = " ".join(capsys.readouterr().out.split())
    assert "--scenario SCENARIO paper-sim" in simulate
    assert "--seed SEED seed of the sensor noise" in simulate


def test_every_option_has_help() -> None:
    from vehicle_stack.cli import build_parser

    def walk(parser: argparse.ArgumentParser) -> list[str]:
        missing = []
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    missing += walk(sub)
            elif action.help is None:
                missing.append(f"{parser.prog} {action.dest}")
        return missing

    assert walk(build_parser()) == []


def test_unknown_command_is_one_line_with_the_commands() -> None:
    proc = vehicle_stack("nope")
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("vehicle-stack: unknown command 'nope' (commands: demo, simulate")


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("plan --route r --out p --gamma -1", "--gamma must be >= 0, got -1"),
        ("plan --route r --out p --gamma 1 --ds 0", "--ds must be > 0, got 0"),
        ("plan --route r --out p --gamma 1 --dv -0.1", "--dv must be > 0, got -0.1"),
        ("plan --route r --out p --gamma 1 --inputs 2.5", "--inputs must be an integer, got '2.5'"),
        ("simulate --scenario flat --out x.log --seed -3", "--seed must be >= 0, got -3"),
        ("experiment paper-planner --runs 0", "--runs must be > 0, got 0"),
        ("map build t.gpx --out m.csv --spacing 0", "--spacing must be > 0, got 0"),
        ("map build t.gpx --out m.csv --smoothing -5", "--smoothing must be >= 0, got -5"),
        ("plan --route r --out p --gamma nan", "--gamma must be >= 0, got nan"),
    ],
)
def test_numeric_option_errors_name_the_option(
    line: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(line.split()) == 2  # bad input, before the command runs
    err = capsys.readouterr().err.splitlines()
    assert err == [f"vehicle-stack: {message}"]


def test_experiment_exit_code_is_1_when_a_check_fails(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    import vehicle_stack.experiments as experiments

    def fake(name: str, out: Path, runs: int | None) -> dict[str, object]:
        return {"rows": [], "acceptance": {"saves energy": True, "within 5 %": ok}}

    for ok, code in ((True, 0), (False, 1)):
        monkeypatch.setattr(experiments, "run_experiment", fake)
        assert main(["experiment", "paper-planner", "--out", str(tmp_path), "--json"]) == code
        out, err = capsys.readouterr()
        assert json.loads(out)["acceptance"]["within 5 %"] is ok
        assert ("acceptance failed: within 5 %" in err) is (not ok)


def test_rejection_reasons_in_the_docs_are_the_codes() -> None:
    import re

    from vehicle_stack.stack.clock import Verdict

    root = Path(__file__).resolve().parents[1]
    code = "".join(
        (root / "vehicle_stack" / f).read_text()
        for f in ("can/codec.py", "can/rx_checks.py", "can/frame_reader.py")
    )
    reasons = {
        word
        for line in code.splitlines()
        if "Rejected(" in line and "class Rejected" not in line
        for word in re.findall(r'"(\w+)"', line)
    }
    reasons |= {v.value for v in Verdict if v is not Verdict.ON_CLOCK}
    docs = (root / "docs" / "cli.md").read_text().split("## Rejection reasons")[1]
    documented = set(re.findall(r"^\| `(\w+)` \|", docs.split("\n## ")[0], re.M))
    assert documented == reasons


def test_demo_table_names_the_estimator_block_as_the_json_does(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The table's row is the JSON's ``ekf`` block (the map-aided estimator, whatever its
    kind), named as such, with the kind from ``estimator``."""
    from vehicle_stack.commands.demo import _print_demo_table

    block = {"rmse_m": 2.98, "final_error_m": 0.8}
    result = {
        "log": "hilly-drive.blf",
        "frames": 10,
        "frames_used": 10,
        "frames_rejected": {},
        "duration_s": 1.0,
        "estimator": "map_odometry",
        "ekf": block,
        "dead_reckoning": {"rmse_m": 32.8, "final_error_m": 57.2},
        "control": {
            "commands": 1,
            "modes": {},
            "solve_us_p50": 1.0,
            "solve_us_p99": 2.0,
            "energy_kwh": 0.4,
        },
        "realtime_factor": 50.0,
        "summary": "s.json",
    }
    _print_demo_table(result)
    rows = capsys.readouterr().out.splitlines()
    row = next(r for r in rows if r.startswith("map-aided estimator"))
    assert row.split("  ")[0] == "map-aided estimator (map_odometry) RMSE / final"
    assert row.endswith("2.98 m / 0.80 m")
    assert not any(r.startswith("map_odometry RMSE") for r in rows)
