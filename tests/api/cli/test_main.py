"""The ``impactlab`` command: --help lists what exists, --version works."""

from __future__ import annotations

import subprocess
import sys

import pytest

from api import cli as _cli
from api import software_version


def test_version_flag(capsys):
    with pytest.raises(SystemExit) as excinfo:
        _cli.main(["--version"])
    assert excinfo.value.code == 0
    assert capsys.readouterr().out.strip() == f"impactlab {software_version()}"


def test_help_lists_every_available_command(capsys):
    with pytest.raises(SystemExit) as excinfo:
        _cli.main(["--help"])
    assert excinfo.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    for name in _cli.COMMANDS:
        assert f"{name} {_cli.command_module(name).HELP}" in out


def test_only_the_chosen_command_module_is_imported():
    code = ("import sys; from api.cli import main\n"
            "try: main(['keys', '--help'])\n"
            "except SystemExit: pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('api.cli._cmd_')))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip().splitlines()[-1] == "['api.cli._cmd_keys']"


def test_unknown_command_module_raises():
    with pytest.raises(ValueError, match="unknown command 'nope'"):
        _cli.command_module("nope")


def test_no_command_prints_help(capsys):
    assert _cli.main([]) == 0
    assert "usage: impactlab" in capsys.readouterr().out


def test_unknown_command_is_an_error(capsys):
    with pytest.raises(SystemExit) as excinfo:
        _cli.main(["no-such-command"])
    assert excinfo.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_module_entry_point_runs():
    result = subprocess.run(
        [sys.executable, "-m", "api", "--version"], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0
    assert result.stdout.startswith("impactlab ")
