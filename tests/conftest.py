"""Shared, expensive artefacts of the suite (session scope) and small helpers.

Simulating ``paper-sim`` and replaying it take a few seconds each, so the seed-7 log, its
replay (with the stack's frames written to an output log) and the true trajectory are made
once per session and shared by the modules that need them.
"""

from __future__ import annotations

import contextlib
import inspect
import io
import json
import signal
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cantools
import cantools.database
import pytest
from hypothesis import HealthCheck, settings

import vehicle_stack
from vehicle_stack.can.codec import Codec
from vehicle_stack.can.profile import load_profile
from vehicle_stack.cli import main
from vehicle_stack.config import Config
from vehicle_stack.io.map_files import load_grade_map
from vehicle_stack.io.route_files import load_route
from vehicle_stack.planning.reference import References
from vehicle_stack.sim.run import Truth, drive
from vehicle_stack.sim.scenarios import Scenario, build_scenario
from vehicle_stack.stack.pipeline import Pipeline

REPO = Path(vehicle_stack.__file__).resolve().parent.parent
DBC_PATH = REPO / "dbc" / "vehicle_stack.dbc"
REPLAY_DIR = REPO / "replay"
BUNDLED_PAPER_LOG = REPLAY_DIR / "paper-sim.log"

# Seeded randomness only: hypothesis derandomized, no example database on disk.
settings.register_profile(
    "vehicle_stack",
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile("vehicle_stack")


@dataclass(frozen=True)
class CliRun:
    rc: int
    out: str
    err: str

    def json(self) -> dict[str, Any]:
        data = json.loads(self.out)
        assert isinstance(data, dict)
        return data


def run_cli(args: Sequence[str]) -> CliRun:
    """``vehicle_stack.cli.main`` in-process with stdout/stderr captured (for fixtures,
    where ``capsys`` is not available)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(args))
    return CliRun(rc, out.getvalue(), err.getvalue())


def simulate_json(out: Path, seed: int = 7, scenario: str = "paper-sim") -> dict[str, Any]:
    run = run_cli(
        ["simulate", "--scenario", scenario, "--seed", str(seed), "--out", str(out), "--json"]
    )
    assert run.rc == 0, run.err
    return run.json()


def replay_json(log: Path, *extra: str) -> dict[str, Any]:
    run = run_cli(["replay", str(log), "--json", *extra])
    assert run.rc == 0, run.err
    return run.json()


def make_pipeline(config: Config, codec: Codec, references: References | None) -> Pipeline:
    """A Pipeline built as replay.py builds it (the grade map is passed on its own when the
    constructor takes one: the EKF being added needs it)."""
    kwargs: dict[str, Any] = {"references": references}
    if "grade_map" in inspect.signature(Pipeline).parameters:
        kwargs["grade_map"] = references.grade_map if references is not None else None
    return Pipeline(config, codec, **kwargs)


# ------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="session")
def db() -> cantools.database.can.Database:
    """The stack's DBC, loaded by cantools in strict mode."""
    database = cantools.database.load_file(str(DBC_PATH), strict=True)
    assert isinstance(database, cantools.database.can.Database)
    return database


@pytest.fixture(scope="session")
def codec() -> Codec:
    return Codec(load_profile("vehicle_stack"))


@pytest.fixture(scope="session")
def paper_references() -> References:
    """References as replay.py builds them for the bundled paper-sim drive."""
    route = load_route(REPLAY_DIR / "paper-sim.route.csv")
    grade_map = load_grade_map(REPLAY_DIR / "paper-sim.map.csv")
    return References(route, grade_map, None)


@dataclass(frozen=True)
class SimulatedLog:
    log: Path
    result: dict[str, Any]  # the simulate JSON


@pytest.fixture(scope="session")
def paper_log(tmp_path_factory: pytest.TempPathFactory) -> SimulatedLog:
    """``simulate --scenario paper-sim --seed 7 --out x.log`` (candump -L format)."""
    out = tmp_path_factory.mktemp("paper-sim") / "x.log"
    return SimulatedLog(out, simulate_json(out))


@dataclass(frozen=True)
class ReplayRun:
    result: dict[str, Any]  # the replay JSON
    out_log: Path  # the stack's frames (commands and status)
    stdout: str


@pytest.fixture(scope="session")
def paper_replay(paper_log: SimulatedLog) -> ReplayRun:
    """``replay x.log --json --out-log commands.log`` of the seed-7 paper-sim log."""
    out_log = paper_log.log.parent / "commands.log"
    run = run_cli(["replay", str(paper_log.log), "--json", "--out-log", str(out_log)])
    assert run.rc == 0, run.err
    return ReplayRun(run.json(), out_log, run.out)


@dataclass(frozen=True)
class PaperTruth:
    scenario: Scenario
    truth: Truth


@pytest.fixture(scope="session")
def paper_truth() -> PaperTruth:
    """The true trajectory of paper-sim seed 7 (what the sensors of the log measured)."""
    scenario = build_scenario("paper-sim", 7)
    return PaperTruth(scenario, drive(scenario))


def default_sigint() -> None:
    """``preexec_fn`` of a child that must take Ctrl-C: SIGINT unblocked and at its default
    (a child inherits an ignored or blocked SIGINT from the test process, which some of the
    libraries under test leave so)."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(autouse=True)
def _no_progress_lines(monkeypatch: pytest.MonkeyPatch) -> None:
    """No progress lines on stderr (a loaded machine makes any run longer than their 2 s
    threshold): the tests that check stderr line by line see only what they test. The
    progress itself is tested in tests/io/test_progress.py, which clears this."""
    monkeypatch.setenv("VEHICLE_STACK_PROGRESS", "0")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The modules that take longest start first: the VM boot (``vcan``), then those with
    slow tests. Under ``make test``'s ``-n 2 --dist loadscope`` each module goes to one
    worker in this order, so the quick ones fill in at the end instead of a long module
    starting last (the order within a module is kept)."""

    def module(item: pytest.Item) -> str:
        return item.nodeid.split("::")[0]

    vm = {module(i) for i in items if i.get_closest_marker("vcan")}
    slow = {module(i) for i in items if i.get_closest_marker("slow")}
    items.sort(key=lambda i: (module(i) not in vm, module(i) not in slow))
