"""``impactlab trials``: list, show, edit (versioned), export (CSV, HDF5, JSON, all fits), delete."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest

from api import cli as _cli
from api.core import TrialMeta
from api.pipeline import fit_stored_trial, process_trial
from api.store import TrialStore
from tests.api.support import drop_recording


@pytest.fixture(scope="module")
def fitted_source(tmp_path_factory):
    """A store with one synthetic drop, tracked and fitted, and one bare trial, built once."""
    data_dir = tmp_path_factory.mktemp("fitted") / "data"
    store = TrialStore(data_dir)
    recording = drop_recording(free_fall_cm=5.0, seed=1)
    trial_id = store.create_trial(TrialMeta.from_recording(recording).to_dict())
    store.put_recording(trial_id, recording)
    process_trial(store, trial_id)
    fit_stored_trial(store, trial_id)
    bare = store.create_trial({"projectile": None, "medium": None, "notes": "footage"})
    return data_dir, trial_id, bare


@pytest.fixture
def fitted(fitted_source, tmp_path):
    """This test's own copy of that store: (TrialStore, fitted trial id, bare trial id)."""
    source, trial_id, bare = fitted_source
    shutil.copytree(source, tmp_path / "data")
    return TrialStore(tmp_path / "data"), trial_id, bare


def _json(capsys, *argv, code=0):
    assert _cli.main(["trials", *argv, "--json"]) == code
    return json.loads(capsys.readouterr().out)


def test_list_filters_and_marks_synthetic(fitted, capsys):
    store, trial_id, bare = fitted
    data = ["--data-dir", str(store.data_dir)]
    listed = _json(capsys, "list", *data)
    assert [t["trial_id"] for t in listed["trials"]] == [trial_id, bare] and listed["count"] == 2
    assert [t["trial_id"] for t in _json(capsys, "list", "--synthetic", *data)["trials"]] == [
        trial_id]
    assert [t["trial_id"] for t in _json(capsys, "list", "--real", *data)["trials"]] == [bare]
    assert _json(capsys, "list", "--fit-status", "failed", *data)["trials"] == []
    assert _cli.main(["trials", "list", *data]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "SYNTHETIC" in lines[2] and "warning" in lines[2] and "unknown" in lines[3]


def test_edit_versions_the_metadata_and_marks_results_stale(fitted, capsys):
    store, trial_id, bare = fitted
    data = ["--data-dir", str(store.data_dir)]
    edited = _json(capsys, "edit", bare, "--projectile", "delrin_ball", "--drop-height", "12",
                   "--cm-per-px", "0.004", *data)
    assert edited["meta_version"] == 2
    assert edited["meta"]["projectile"]["slug"] == "delrin_ball"
    assert edited["meta"]["free_fall_cm"] == 12.0 and edited["meta"]["camera"]["cm_per_px"] == 0.004
    shown = _json(capsys, "show", bare, *data)
    assert [h["meta_version"] for h in shown["history"]] == [1, 2]
    assert shown["history"][0]["meta"]["projectile"] is None
    _json(capsys, "edit", trial_id, "--notes", "checked", *data)
    assert store.read_fit(trial_id)["stale"] is True
    assert _cli.main(["trials", "edit", trial_id, "--projectile", "granite", *data]) == 2
    assert "unknown projectile 'granite'" in capsys.readouterr().err
    assert _cli.main(["trials", "edit", trial_id, *data]) == 2
    assert "nothing to change" in capsys.readouterr().err
    assert _cli.main(["trials", "show", "ffffffffffffffff", *data]) == 1


def test_fit_refuses_an_unknown_projectile_until_edited(fitted, capsys):
    store, _, bare = fitted
    recording = drop_recording(free_fall_cm=5.0, seed=2)
    store.put_recording(bare, recording)
    process_trial(store, bare)
    data = ["--data-dir", str(store.data_dir)]
    assert _cli.main(["fit", bare, *data]) == 1
    out = capsys.readouterr().out
    assert f"trial '{bare}' has no projectile (unknown): give one with `impactlab trials edit" in out
    _json(capsys, "edit", bare, "--projectile", "steel_ball_2p54cm", "--medium", "glass_beads",
          *data)
    assert _cli.main(["fit", bare, *data]) == 0


def test_export_writes_csv_hdf5_json_and_all_fits(fitted, capsys, tmp_path):
    store, trial_id, _ = fitted
    data = ["--data-dir", str(store.data_dir)]
    out = _json(capsys, "export", trial_id, "--out", str(tmp_path / "x"), "--all-fits",
                str(tmp_path / "fits.csv"), *data)
    names = sorted(p.name for p in (tmp_path / "x").iterdir())
    assert names == ["fit-1.json", "track-1.csv", "track-1.h5", "trial.json"]
    assert out["n_fits"] == 1
    text = (tmp_path / "x" / "track-1.csv").read_text().splitlines()
    assert text[0] == "# z_origin: surface (z from the surface)"
    rows = list(csv.DictReader(text[1:]))
    fit = store.read_fit(trial_id)
    z = np.array([float(r["z_cm"]) for r in rows])
    track = store.read_track(trial_id)
    np.testing.assert_allclose(z, track["z_cm"] - fit["impact"]["z_contact_cm"])
    contact = fit["impact"]["contact_index"]
    assert z[0] > 0 and abs(z[contact]) < 0.01 and z[-1] < 0  # above, at, below the surface
    (row,) = list(csv.DictReader(open(tmp_path / "fits.csv")))
    assert (row["trial_id"], row["status"], row["reasons"], row["synthetic"]) == (
        trial_id, "warning", "synthetic_source", "1")
    assert float(row["k_g_s2"]) == pytest.approx(fit["k_g_s2"])


def test_delete_needs_yes(fitted, capsys):
    store, trial_id, _ = fitted
    data = ["--data-dir", str(store.data_dir)]
    assert _cli.main(["trials", "delete", trial_id, *data]) == 2
    assert "add --yes" in capsys.readouterr().err
    assert _json(capsys, "delete", trial_id, "--yes", *data) == {"deleted": trial_id}
    assert [t["trial_id"] for t in store.list_trials()] != [trial_id]
