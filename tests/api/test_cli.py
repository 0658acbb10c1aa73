"""The ``impactlab`` command: --help lists what exists, --version works."""

from __future__ import annotations

import subprocess
import sys

import pytest

from api import _cli, software_version


def test_version_flag(capsys):
    with pytest.raises(SystemExit) as excinfo:
        _cli.main(["--version"])
    assert excinfo.value.code == 0
    assert capsys.readouterr().out.strip() == f"impactlab {software_version()}"


def test_help_lists_every_available_command(capsys):
    with pytest.raises(SystemExit) as excinfo:
        _cli.main(["--help"])
    assert excinfo.value.code == 0
    out = capsys.readouterr().out
    available = _cli._available_commands()
    for name in available:
        assert name in out
    for name in set(_cli.COMMAND_NAMES) - set(available):
        assert f"    {name} " not in out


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
