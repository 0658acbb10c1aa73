"""Track files: the stated error model round-trips; files without one (older ones) still load."""

from __future__ import annotations

import json

import h5py
import numpy as np

from api.store._trackfile import read_track_file, write_track_file
from velocimetry import ErrorModel

_HEADER = {"trial_id": "t1", "created": "2026-01-01T00:00:00Z", "software_version": "0",
           "track_version": 1}


def _track(n=6, **extra):
    t = np.arange(n) * 1e-4
    return {"t_s": t, "z_cm": -t**2, "z_err_cm": np.full(n, 1e-5), "valid": np.ones(n, bool),
            "cm_per_px": 0.0035, "scale_rel_err": 0.0, **extra}


def test_error_model_round_trips(tmp_path):
    model = ErrorModel(np.array([1e-5, 2e-5, np.nan, 1e-5, 1e-5, 3e-5]), (1e-10, 2e-9), (0.05, 0.5))
    write_track_file(tmp_path / "a.h5", _track(error_model=model), header=_HEADER, provenance={})
    back = read_track_file(tmp_path / "a.h5")["error_model"]
    assert np.array_equal(back["white_err_cm"], model.white_err_cm, equal_nan=True)
    assert back["corr_var_cm2"] == (1e-10, 2e-9) and back["corr_length_cm"] == (0.05, 0.5)
    with h5py.File(tmp_path / "a.h5") as handle:
        group = handle["entry/process/error_model"]
        assert group["white"].attrs["units"] == "cm" and group.attrs["NX_class"] == "NXcollection"
    # its JSON form (Track.to_dict) too, with no slow parts
    write_track_file(tmp_path / "b.h5", _track(error_model=ErrorModel(np.full(6, 1e-5)).to_dict()),
                     header=_HEADER, provenance={})
    back = read_track_file(tmp_path / "b.h5")["error_model"]
    assert back["corr_var_cm2"] == () and np.allclose(back["white_err_cm"], 1e-5)


def test_files_without_an_error_model_load(tmp_path):
    write_track_file(tmp_path / "new.h5", _track(), header=_HEADER, provenance={})
    assert read_track_file(tmp_path / "new.h5")["error_model"] is None
    # a file as written before error models, scale errors and verdicts
    with h5py.File(tmp_path / "old.h5", "w") as handle:
        entry = handle.create_group("entry")
        for key, value in _HEADER.items():
            entry.attrs[key] = value
        process = entry.create_group("process")
        for name in ("t", "z", "v", "a"):
            process.create_dataset(name, data=np.zeros(4))
        process.create_dataset("valid", data=np.ones(4, bool))
        errors = process.create_group("errors")
        for name in ("z", "v", "a"):
            errors.create_dataset(name, data=np.zeros(4))
        for name in ("settings", "quality", "provenance"):
            process.create_dataset(name, data=json.dumps({}))
    old = read_track_file(tmp_path / "old.h5")
    assert old["error_model"] is None and np.isnan(old["scale_rel_err"])
    assert old["verdict"] == {"status": None, "reasons": []}
