"""The command line's parsers: one-line errors, and options added at first use.

``Parser`` is the top-level parser of ``cli.py``; ``LazyParser`` the commands' (their bus
options come from python-can, imported only when that command's parser is used, so that
``vehicle-stack --help`` loads no python-can).
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from vehicle_stack.errors import InputError


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2); an unknown command is named with the list of
    commands. An option's value out of its range (``commands/_options.py``) is bad input,
    an :class:`InputError` naming the option, ``vehicle-stack: --gamma must be >= 0, got
    -1``: ``main`` returns 2 as for any bad input."""

    def error(self, message: str) -> NoReturn:
        choice = re.match(
            r"argument command: invalid choice: '?([^' ]*)'? \(choose from (.*)\)", message
        )
        if choice:
            names = choice.group(2).replace("'", "")
            message = f"unknown command {choice.group(1)!r} (commands: {names})"
        else:
            option = re.match(r"argument ([^:]+): (must .*)", message)
            if option:
                raise InputError(f"{option.group(1).split('/')[-1]} {option.group(2)}")
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


class LazyParser(Parser):
    """An ArgumentParser that runs its ``deferred`` functions (each adds options) before
    its first parse or help. The subcommands' parser class (``cli.build_parser``)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.deferred: list[Callable[[argparse.ArgumentParser], None]] = []

    def _realize(self) -> None:
        while self.deferred:
            self.deferred.pop(0)(self)

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        self._realize()
        return super().parse_known_args(args, namespace)

    def format_help(self) -> str:
        self._realize()
        return super().format_help()

    def format_usage(self) -> str:
        self._realize()
        return super().format_usage()
