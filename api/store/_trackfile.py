"""Track files (``track-<n>.h5``) in NeXus layout: /entry/process with units.

    /entry               NXentry: trial_id, created, software_version, track_version
    /entry/process       NXprocess: settings, quality, provenance, verdict (JSON strings),
                         t (s), z (cm), v (cm/s), a (cm/s^2), valid, cm_per_px,
                         scale_rel_err (the 1-sigma relative error of the length scale,
                         common to every sample)
    /entry/process/errors  NXcollection: z (cm), v (cm/s), a (cm/s^2)
    /entry/process/error_model  NXcollection, only when velocimetry stated one
                         (``Track.error_model``): white (cm, per sample), attrs
                         corr_var (cm^2) and corr_length (cm) of the parts
                         correlated along the rod
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from api.core import json_safe

# (dict key, dataset name, units)
_SERIES = (
    ("t_s", "t", "s"),
    ("z_cm", "z", "cm"),
    ("v_cm_s", "v", "cm/s"),
    ("a_cm_s2", "a", "cm/s^2"),
)
_ERRORS = (
    ("z_err_cm", "z", "cm"),
    ("v_err_cm_s", "v", "cm/s"),
    ("a_err_cm_s2", "a", "cm/s^2"),
)


def _field(track: object, name: str, default: object = None) -> object:
    if isinstance(track, dict):
        return track.get(name, default)
    return getattr(track, name, default)


def track_arrays(track: object) -> dict[str, np.ndarray]:
    """The time series of a ``velocimetry.Track`` (or a dict with the same keys)."""
    t_s = np.asarray(_field(track, "t_s"), dtype=float)
    if t_s.ndim != 1 or t_s.size == 0:
        raise ValueError(f"`track.t_s` must be a non-empty 1-d array, got shape {t_s.shape}")
    arrays = {"t_s": t_s}
    for key, _, _ in _SERIES[1:] + _ERRORS:
        value = _field(track, key)
        column = np.full(t_s.shape, np.nan) if value is None else np.asarray(value, dtype=float)
        if column.shape != t_s.shape:
            raise ValueError(f"`track.{key}` must have shape {t_s.shape}, got {column.shape}")
        arrays[key] = column
    valid = _field(track, "valid")
    arrays["valid"] = (
        np.isfinite(arrays["z_cm"]) if valid is None else np.asarray(valid, dtype=bool)
    )
    if arrays["valid"].shape != t_s.shape:
        raise ValueError(f"`track.valid` must have shape {t_s.shape}")
    return arrays


def _error_model(track: object) -> dict | None:
    """``Track.error_model`` (an ErrorModel or its dict) as arrays, or None."""
    model = _field(track, "error_model")
    if model is None:
        return None
    white, variances, lengths = (_field(model, name) for name in
                                 ("white_err_cm", "corr_var_cm2", "corr_length_cm"))
    white = np.asarray([np.nan if v is None else v for v in white], dtype=float)
    return {"white_err_cm": white, "corr_var_cm2": tuple(float(v) for v in variances or ()),
            "corr_length_cm": tuple(float(v) for v in lengths or ())}


def write_track_file(path: Path, track: object, *, header: dict, provenance: dict,
                     verdict: dict | None = None) -> dict:
    """Write ``track`` to ``path`` (a new file); return its summary for the index.

    ``verdict`` is ``{"status", "reasons"}`` (``api.pipeline``'s judgement of
    the track); the summary repeats its status.
    """
    arrays = track_arrays(track)
    settings = json_safe(_field(track, "settings", {}) or {})
    quality = json_safe(_field(track, "quality", {}) or {})
    cm_per_px = _field(track, "cm_per_px")
    scale_rel_err = _field(track, "scale_rel_err")
    error_model = _error_model(track)
    if error_model is not None and error_model["white_err_cm"].shape != arrays["t_s"].shape:
        raise ValueError(f"`track.error_model.white_err_cm` must have shape {arrays['t_s'].shape}, "
                         f"got {error_model['white_err_cm'].shape}")
    with h5py.File(path, "w") as handle:
        entry = handle.create_group("entry")
        entry.attrs["NX_class"] = "NXentry"
        for key, value in header.items():
            entry.attrs[key] = value
        process = entry.create_group("process")
        process.attrs["NX_class"] = "NXprocess"
        process.attrs["program"] = "impactlab velocimetry.track"
        process.attrs["version"] = str(header.get("software_version", ""))
        process.create_dataset("settings", data=json.dumps(settings, allow_nan=False))
        process.create_dataset("quality", data=json.dumps(quality, allow_nan=False))
        process.create_dataset("provenance", data=json.dumps(json_safe(provenance), allow_nan=False))
        if verdict is not None:
            process.create_dataset("verdict", data=json.dumps(json_safe(verdict), allow_nan=False))
        if cm_per_px is not None:
            process.attrs["cm_per_px"] = float(cm_per_px)
        if scale_rel_err is not None:
            process.attrs["scale_rel_err"] = float(scale_rel_err)
        for key, name, units in _SERIES:
            process.create_dataset(name, data=arrays[key]).attrs["units"] = units
        process.create_dataset("valid", data=arrays["valid"])
        errors = process.create_group("errors")
        errors.attrs["NX_class"] = "NXcollection"
        for key, name, units in _ERRORS:
            errors.create_dataset(name, data=arrays[key]).attrs["units"] = units
        if error_model is not None:
            group = process.create_group("error_model")
            group.attrs["NX_class"] = "NXcollection"
            group.create_dataset("white", data=error_model["white_err_cm"]).attrs["units"] = "cm"
            group.attrs["corr_var"] = np.asarray(error_model["corr_var_cm2"], dtype=float)
            group.attrs["corr_var_units"] = "cm^2"
            group.attrs["corr_length"] = np.asarray(error_model["corr_length_cm"], dtype=float)
            group.attrs["corr_length_units"] = "cm"
        handle.flush()
    valid = arrays["valid"]
    return {
        "n_samples": int(valid.size),
        "n_valid": int(valid.sum()),
        "t_start_s": json_safe(arrays["t_s"][0]),
        "t_end_s": json_safe(arrays["t_s"][-1]),
        "preset": settings.get("preset") if isinstance(settings, dict) else None,
        "status": (verdict or {}).get("status"),
    }


def read_track_file(path: Path) -> dict:
    """Read a track file written by :func:`write_track_file`."""
    with h5py.File(path, "r") as handle:
        entry = handle["entry"]
        process = entry["process"]
        out: dict[str, object] = {}
        for key, name, _ in _SERIES:
            out[key] = process[name][()]
        for key, name, _ in _ERRORS:
            out[key] = process["errors"][name][()]
        out["valid"] = process["valid"][()].astype(bool)
        for name in ("settings", "quality", "provenance", "verdict"):
            if name not in process:  # files written before verdicts
                out[name] = {"status": None, "reasons": []}
                continue
            raw = process[name][()]
            out[name] = json.loads(raw.decode() if isinstance(raw, bytes) else raw)
        out["cm_per_px"] = float(process.attrs["cm_per_px"]) if "cm_per_px" in process.attrs else None
        # tracks written before velocimetry reported it: unknown (NaN), not zero
        out["scale_rel_err"] = float(process.attrs.get("scale_rel_err", np.nan))
        out["error_model"] = None  # files without one (and all written before it): fitting fits its own
        if "error_model" in process:
            group = process["error_model"]
            out["error_model"] = {
                "white_err_cm": group["white"][()],
                "corr_var_cm2": tuple(float(v) for v in np.atleast_1d(group.attrs["corr_var"])),
                "corr_length_cm": tuple(float(v) for v in np.atleast_1d(group.attrs["corr_length"])),
            }
        out["version"] = int(entry.attrs["track_version"])
        out["created"] = str(entry.attrs["created"])
        out["trial_id"] = str(entry.attrs["trial_id"])
    return out
