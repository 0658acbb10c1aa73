"""One vocabulary on the command line: --json everywhere (errors included), no tracebacks
for user errors, flags named as typed, each warning once, quiet on a closed pipe."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings


import pytest

import fitting
from api import cli as _cli
from api.cli._errors import as_flags
from api.cli._options import known_track_settings


def test_predict_list_json_is_the_catalogue(capsys):
    assert _cli.main(["predict", "--list", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [p["slug"] for p in out["projectiles"]] == sorted(fitting.PROJECTILES)
    assert [m["slug"] for m in out["media"]] == sorted(fitting.MEDIA)
    assert all(p["mass_g"] > 0 for p in out["projectiles"])


def test_keys_json(tmp_path, capsys):
    data = str(tmp_path / "data")
    assert _cli.main(["keys", "create", "--scope", "write", "--json", "--data-dir", data]) == 0
    created = json.loads(capsys.readouterr().out)
    assert created["key"].startswith("ilk_") and created["scope"] == "write"
    assert _cli.main(["keys", "list", "--json", "--data-dir", data]) == 0
    listed = json.loads(capsys.readouterr().out)["keys"]
    assert [(k["key_id"], k["scope"]) for k in listed] == [(created["key_id"], "write")]
    assert _cli.main(["keys", "revoke", "nope", "--json", "--data-dir", data]) == 1
    assert json.loads(capsys.readouterr().out) == {"error": {
        "command": "keys revoke", "message": "unknown key 'nope'", "exit_code": 1}}


def test_errors_are_json_under_json(tmp_path, capsys):
    code = _cli.main(["fit", "abc", "--json", "--data-dir", str(tmp_path / "none")])
    captured = capsys.readouterr()
    assert code == 2 and captured.err == ""
    assert json.loads(captured.out) == {"error": {
        "command": "fit", "exit_code": 2,
        "message": f"'abc' is not a file and there is no trial store at {tmp_path / 'none'}"}}
    assert _cli.main(["predict", "--m", "1", "--json"]) == 2
    error = json.loads(capsys.readouterr().out)["error"]
    assert error["message"].endswith("missing --k, --d1, --v0")


def test_unknown_setting_names_it_and_the_known_ones(tmp_path, capsys):
    assert _cli.main(["process", "x.h5", "--set", "foo=1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("impactlab process: error: unknown `--set` setting 'foo'; known: ")
    for name in ("sg_window", "pitch_px", "roi"):
        assert name in known_track_settings() and name in err


def test_messages_name_the_flags():
    assert as_flags("`frame_rate_hz` is required") == "--frame-rate is required"
    assert as_flags("set camera.cm_per_px or camera.stripe_pitch_cm") == (
        "set --cm-per-px or --stripe-pitch")
    assert as_flags("the frame_rate_hz_x field") == "the frame_rate_hz_x field"


def test_each_warning_is_printed_once_without_source_lines(monkeypatch, capsys):
    module = _cli.command_module("predict")

    def noisy(args):
        for _ in range(3):
            warnings.warn("the same thing", RuntimeWarning, stacklevel=1)
        warnings.warn("another thing", UserWarning, stacklevel=1)
        return 0

    monkeypatch.setattr(module, "run", noisy)
    assert _cli.main(["predict", "--list"]) == 0
    assert capsys.readouterr().err == ("impactlab predict: warning: the same thing\n"
                                       "impactlab predict: warning: another thing\n")


def test_a_closed_pipe_ends_quietly():
    code = ("import sys; from api.cli import main; sys.exit(main(['predict', '--m', '70', '--k',"
            " '1e5', '--d1', '8', '--v0', '200', '--trajectory', '20000', '--json']))")
    process = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE)
    process.stdout.readline()
    process.stdout.close()  # like `| head -1`
    _, err = process.communicate(timeout=100)
    assert process.returncode == 0
    assert b"Traceback" not in err and err == b""


def test_usage_errors_are_json_under_json(capsys):
    with pytest.raises(SystemExit) as excinfo:
        _cli.main(["fit", "--json", "--model"])
    assert excinfo.value.code == 2
    captured = capsys.readouterr()
    assert json.loads(captured.out) == {"error": {
        "command": "fit", "message": "argument --model: expected one argument", "exit_code": 2}}
    with pytest.raises(SystemExit):
        _cli.main(["fit", "--model"])
    assert "error: argument --model: expected one argument" in capsys.readouterr().err
