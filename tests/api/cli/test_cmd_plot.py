"""``impactlab plot``: a figure of a file or a stored trial, z from the surface, fit drawn."""

from __future__ import annotations

import json

import pytest

from api import cli as _cli
from api.pipeline import fit_stored_trial, process_trial
from api.store import TrialStore
from tests.api.support import drop_recording


def test_plot_a_file(tmp_path, capsys):
    path = tmp_path / "drop.h5"
    drop_recording(free_fall_cm=5.0, seed=1).save(path)
    out = tmp_path / "drop.svg"
    assert _cli.main(["plot", str(path), "--out", str(out), "--json"]) == 0
    drawn = json.loads(capsys.readouterr().out)
    assert drawn["z_origin"] == "surface" and drawn["fit"] is True
    assert drawn["status"] == "warning" and drawn["n_points"] > 100
    text = out.read_text()
    assert text.startswith("<?xml") and "contact" in text and "Eq. 2 fit" in text


@pytest.mark.parametrize("fitted", [True, False])
def test_plot_a_stored_trial(tmp_path, capsys, fitted):
    from api.core import TrialMeta

    store = TrialStore(tmp_path / "data")
    recording = drop_recording(free_fall_cm=5.0, seed=1)
    trial_id = store.create_trial(TrialMeta.from_recording(recording).to_dict())
    store.put_recording(trial_id, recording)
    process_trial(store, trial_id)
    if fitted:
        fit_stored_trial(store, trial_id)
    out = tmp_path / "t.png"
    assert _cli.main(["plot", trial_id, "--data-dir", str(store.data_dir), "--out", str(out),
                      "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["z_origin"] == "surface"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert store.list_fits(trial_id) == ([1] if fitted else [])  # plotting stores nothing


def test_plot_errors(tmp_path, capsys):
    assert _cli.main(["plot", "ffffffffffffffff", "--data-dir", str(tmp_path)]) == 2
    assert "no trial store at" in capsys.readouterr().err
    path = tmp_path / "drop.h5"
    drop_recording(free_fall_cm=5.0, seed=1).save(path)
    assert _cli.main(["plot", str(path), "--out", str(tmp_path / "x.jpg")]) == 2
    assert "--out must end in .png, .pdf or .svg, got 'x.jpg'" in capsys.readouterr().err
