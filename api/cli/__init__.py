"""The ``impactlab`` command: the entry point and one module per sub-command,
with the options and the table/JSON formatting they share.

The top of the building: may import every other room of ``api``; nothing
imports it.
"""

from ._main import COMMANDS, build_parser, command_module, main

__all__ = ["COMMANDS", "build_parser", "command_module", "main"]
