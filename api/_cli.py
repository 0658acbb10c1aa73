"""The ``impactlab`` command: one sub-command per module ``api._cmd_<name>``.

Each sub-command module defines ``HELP`` (one line), ``add_arguments(parser)``
and ``run(args) -> int``. Modules are discovered by name, so ``--help`` lists
exactly the commands that exist; a module is imported only when ``--help`` or
its command needs it.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from collections.abc import Sequence

from ._version import software_version

# The order in which sub-commands are listed (design.md).
COMMAND_NAMES = (
    "demo",
    "acquire",
    "process",
    "fit",
    "predict",
    "serve",
    "keys",
    "reprocess",
    "bench",
    "figures",
)


def _available_commands() -> dict[str, object]:
    commands = {}
    for name in COMMAND_NAMES:
        module_name = f"api._cmd_{name}"
        if importlib.util.find_spec(module_name) is None:
            continue
        commands[name] = importlib.import_module(module_name)
    return commands


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every sub-command that exists."""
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
    for name, module in _available_commands().items():
        sub = subparsers.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``impactlab`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 0
    return int(args._run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
