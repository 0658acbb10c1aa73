"""The ``impactlab`` entry point: one sub-command per module ``api.cli._cmd_<name>``.

Each sub-command module defines ``HELP`` (one line), ``add_arguments(parser)``
and ``run(args) -> int``; :data:`COMMANDS` lists them in the order of
``impactlab --help``.

The one deliberate lazy import of the application layer: a command module
imports what it needs at its top (the scientific stack, FastAPI, matplotlib),
which costs ~2 s on 2 cores for all of them together, so only the module of
the command being run is imported (measured on 2 cores: ``impactlab keys
--help`` 1.0 s, against 2.1 s when every command is imported). ``impactlab --help`` imports them all. A missing or broken command
module raises, it never disappears from the help.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from importlib import import_module

from api.core._version import software_version

COMMANDS = ("demo", "acquire", "process", "fit", "predict", "serve", "keys", "reprocess",
            "bench", "figures")
"""The sub-commands, in the order of ``impactlab --help``."""


def command_module(name: str):
    """The module ``api.cli._cmd_<name>`` of a sub-command in :data:`COMMANDS`."""
    if name not in COMMANDS:
        raise ValueError(f"unknown command {name!r}; commands: {', '.join(COMMANDS)}")
    return import_module(f"api.cli._cmd_{name}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser: every sub-command, or only ``only`` (with one-line helps for the rest)."""
    parser = argparse.ArgumentParser(
        prog="impactlab",
        description=(
            "Acquisition and analysis of granular impact experiments "
            "(Katsuragi & Durian force law m a = -m g + m v^2/d1 + k|z|)."
        ),
    )
    parser.add_argument(
        "--version", action="version", version=f"impactlab {software_version()}"
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        if only is not None and name != only:
            subparsers.add_parser(name)
            continue
        module = command_module(name)
        sub = subparsers.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``impactlab`` console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    first = next((arg for arg in argv if not arg.startswith("-")), None)
    parser = build_parser(first if first in COMMANDS else None)
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 0
    return int(args._run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
