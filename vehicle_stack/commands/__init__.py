"""The ``vehicle-stack`` commands, one module each (``cli.COMMANDS`` lists them in order).

A command module has ``add_parser(subparsers)``, which adds the command's parser with
``func=run``, and ``run(args)``, which returns the command's JSON (a dict, printed by
``cli.main``) or None when it printed its own output. At import time a command module
needs only the standard library, ``vehicle_stack.errors`` and the other command modules:
what a command runs (numpy, scipy, the stack, Zenoh, MCAP, python-can) is imported in its
functions, so that ``vehicle-stack --help`` loads none of it.
"""

from __future__ import annotations

import argparse
from typing import TypeAlias

Subparsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"
