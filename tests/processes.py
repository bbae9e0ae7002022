"""Child processes of the tests: the stack's command line, the environment its children
run in, a free loopback endpoint, and waiting for the line that says a child is up."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from typing import IO

from vehicle_stack.telemetry.zenoh_conf import free_tcp_endpoint

STACK = [sys.executable, "-m", "vehicle_stack"]

__all__ = ["STACK", "child_env", "free_tcp_endpoint", "start_child", "wait_for_line"]


def child_env(**extra: str) -> dict[str, str]:
    """This process's environment, unbuffered, no progress lines (tests/conftest.py)."""
    return {**os.environ, "PYTHONUNBUFFERED": "1", "VEHICLE_STACK_PROGRESS": "0", **extra}


def wait_for_line(stream: IO[str] | None, text: str, what: str) -> str:
    """Read ``stream`` until a line containing ``text``; the child ending first fails."""
    assert stream is not None
    line = ""
    while text not in line:
        line = stream.readline()
        assert line, f"{what} ended before it said {text!r}"
    return line


def start_child(cmd: Sequence[str], env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    """``cmd`` as a child with text pipes, in ``child_env()`` unless given, that takes
    Ctrl-C (SIGINT at its default: ``tests.conftest.default_sigint``)."""
    from tests.conftest import default_sigint

    return subprocess.Popen(
        list(cmd),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=child_env() if env is None else env,
        preexec_fn=default_sigint,
    )
