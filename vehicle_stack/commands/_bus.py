"""The bus options of every command that opens a CAN bus: python-can's own
(``can.cli.add_bus_arguments``: ``-i/--interface -c/--channel -b/--bitrate --fd
--data-bitrate --timing --bus-kwargs``), so that a command line written for
``python -m can.logger`` works here too.

``import can`` costs about 0.2 s, twice what ``vehicle-stack --help`` takes in all. So the
options are added when the command's own parser is first used (``LazyParser``: parsing or
help), not when the top-level parser is built: ``vehicle-stack --help`` loads no
python-can, ``vehicle-stack run --help`` does.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from typing import TYPE_CHECKING, Any

from vehicle_stack.commands._parser import LazyParser
from vehicle_stack.errors import InputError

if TYPE_CHECKING:
    import can

BUS_OPTIONS = ("interface", "channel", "bitrate", "fd", "data_bitrate", "timing", "bus_kwargs")


def add_bus_options(p: argparse.ArgumentParser, group_title: str = "bus arguments") -> None:
    """python-can's bus options on ``p`` (at once, or at its first use for a LazyParser)."""

    def add(parser: argparse.ArgumentParser) -> None:
        import can.cli

        can.cli.add_bus_arguments(parser, group_title=group_title)
        for action in parser._actions:
            if action.dest == "timing":
                action.__class__ = _quiet(type(action))

    if isinstance(p, LazyParser):
        p.deferred.append(add)
    else:
        add(p)


def _quiet(cls: type[argparse.Action]) -> type[argparse.Action]:
    """python-can's ``--timing`` action prints the timing it parsed on stdout: on stderr
    here, so that ``--json``'s stdout stays one JSON object."""

    class Quiet(cls):  # type: ignore[valid-type, misc]
        def __call__(self, *args: Any, **kwargs: Any) -> None:
            with contextlib.redirect_stdout(sys.stderr):
                super().__call__(*args, **kwargs)

    return Quiet


def bus_named(args: argparse.Namespace) -> bool:
    """Any bus option given on the command line (python-can's options are absent from
    the namespace unless given)."""
    return any(name in args for name in BUS_OPTIONS)


def bus_label(args: argparse.Namespace) -> str:
    """``interface:channel`` as given (what is not given comes from python-can's config)."""
    return ":".join(str(getattr(args, k, f"<{k}: python-can config>")) for k in BUS_OPTIONS[:2])


def open_bus_from_args(args: argparse.Namespace) -> can.BusABC:
    """The bus the options name (``can.cli.create_bus_from_namespace``; what is not given
    comes from python-can's config file or environment, as in its own tools). A bus that
    cannot be opened is an InputError naming it."""
    import can.cli

    from vehicle_stack.stack.live import live_bus_kwargs

    kwargs = live_bus_kwargs(getattr(args, "interface", None))
    kwargs.update(getattr(args, "bus_kwargs", {}))  # the user's keyword arguments win
    ns = argparse.Namespace(**{k: v for k, v in vars(args).items() if k != "bus_kwargs"})
    try:
        return can.cli.create_bus_from_namespace(ns, **kwargs)
    except argparse.ArgumentError as exc:
        cause = exc.__cause__ or exc
        raise InputError(f"cannot open CAN bus {bus_label(args)}: {cause}") from None
