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

Around every command: each warning is printed once, as ``impactlab
<command>: warning: <message>`` without source lines; OpenCV's own log is
silenced (``OPENCV_LOG_LEVEL``, ``cv2.utils.logging``); a closed stdout
(``impactlab ... --json | head``) ends the command quietly; a domain error
(``api.core.StoreError``) is reported without a traceback. Exit codes: 0
done, 1 some target failed, 2 usage or input error (``api.cli._options``).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Sequence
from contextlib import contextmanager
from importlib import import_module

from api.core._version import software_version

from ._errors import EXIT_USAGE, fail, json_errors, set_json_errors

COMMANDS = ("demo", "acquire", "process", "fit", "predict", "trials", "plot", "serve", "keys",
            "reprocess", "bench", "figures")
"""The sub-commands, in the order of ``impactlab --help``."""


def command_module(name: str):
    """The module ``api.cli._cmd_<name>`` of a sub-command in :data:`COMMANDS`."""
    if name not in COMMANDS:
        raise ValueError(f"unknown command {name!r}; commands: {', '.join(COMMANDS)}")
    return import_module(f"api.cli._cmd_{name}")


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors come as JSON on stdout under ``--json``."""

    def error(self, message: str):
        if json_errors():
            fail(self.prog.removeprefix("impactlab ").strip() or "impactlab", message, EXIT_USAGE)
            self.exit(EXIT_USAGE)
        super().error(message)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser: every sub-command, or only ``only`` (with one-line helps for the rest)."""
    parser = _Parser(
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


@contextmanager
def _warnings_once(command: str):
    """Print each distinct warning once, as ``impactlab <command>: warning: <message>``."""
    seen: set[str] = set()
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        text = str(message)
        if text in seen:
            return
        seen.add(text)
        print(f"impactlab {command}: warning: {text}", file=file or sys.stderr)

    with warnings.catch_warnings():  # the filters stay (library deprecations stay hidden)
        warnings.showwarning = show
        try:
            yield
        finally:
            warnings.showwarning = previous


def _quiet_opencv() -> None:
    """Silence OpenCV's own log (its warnings leak past Python's)."""
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    cv2 = sys.modules.get("cv2")
    if cv2 is not None:
        try:
            cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
        except AttributeError:  # a build without the logging utilities
            pass


def _stdout_closed() -> int:
    """The reader closed stdout (``| head``): point it at devnull so exit is quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no real file descriptor (tests)
        pass
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``impactlab`` console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    first = next((arg for arg in argv if not arg.startswith("-")), None)
    command = first if first in COMMANDS else None
    _quiet_opencv()
    with _warnings_once(command or "impactlab"):  # import-time warnings too
        parser = build_parser(command)
        set_json_errors("--json" in argv)
        try:
            args = parser.parse_args(argv)
        finally:
            set_json_errors(False)
        if getattr(args, "_run", None) is None:
            parser.print_help()
            return 0
        set_json_errors(bool(getattr(args, "json", False)))
        _quiet_opencv()
        try:
            return int(args._run(args) or 0)
        except BrokenPipeError:
            return _stdout_closed()
        except Exception as error:  # domain errors only; anything else is a bug: traceback
            from api.core import StoreError

            if isinstance(error, StoreError):
                return fail(args.command, str(error))
            raise
        finally:
            set_json_errors(False)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
