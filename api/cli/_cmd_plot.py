"""``impactlab plot``: z(t), v(t), a(t) and v(z) of one trial or file, with the fit.

    impactlab plot TRIAL [--data-dir DIR] [--out trial.png]
    impactlab plot drop.h5 --out drop.pdf          # PNG, PDF or SVG by suffix

The track's latest version (or ``--track-version``) and the newest fit of it
(fitted now, not stored, when there is none; files are always fitted now).
z is from the surface once the contact is located ("from first frame"
otherwise, said in the axis label); the contact and the stop are marked on
every time panel, and v(z) shows the fitted Eq. 2 curve with its residuals.
Matplotlib with the Agg backend (no display needed).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
import numpy as np  # noqa: E402

import acquisition  # noqa: E402
import fitting  # noqa: E402
from api.core import StoreError, TrialMeta, fit_json, fit_params  # noqa: E402
from api.pipeline import (  # noqa: E402
    impact_segment,
    judge_track,
    judged_fit,
    recording_mass_g,
    track_as_dict,
    track_recording,
    z_from_surface,
)
from api.store import TrialStore  # noqa: E402

from ._format import dumps  # noqa: E402
from ._options import (add_catalogue, add_data_dir, add_json, data_dir, fail,  # noqa: E402
                       lab_catalogue)

HELP = "Plot z(t), v(t), a(t) and v(z) of a trial or file with the fit, contact and stop."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", metavar="TRIAL|FILE", help="trial id in --data-dir or a recording file")
    add_data_dir(parser)
    parser.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help="figure file (.png, .pdf, .svg; default <target>.png)")
    parser.add_argument("--track-version", type=int, default=None,
                        help="trials: plot this track version (default latest)")
    parser.add_argument("--mass-g", type=float, default=None,
                        help="files: projectile mass [g] when the recording lacks it")
    parser.add_argument("--projectile", default=None, help="files: projectile slug for its mass")
    parser.add_argument("--cm-per-px", type=float, default=None,
                        help="files: scale for recordings without calibration [cm/px]")
    add_catalogue(parser)
    add_json(parser)


def _from_file(path: Path, args) -> tuple[dict, dict | None, str]:
    recording = acquisition.read_recording(path)
    calibration = {"cm_per_px": float(args.cm_per_px)} if args.cm_per_px else None
    track = track_recording(recording, {}, calibration=calibration)
    arrays = {**track_as_dict(track), "quality": track.quality, "cm_per_px": track.cm_per_px}
    mass_g = args.mass_g
    if mass_g is None and args.projectile is not None:
        mass_g = lab_catalogue(args).projectile(args.projectile).mass_g
    if mass_g is None:
        mass_g = recording_mass_g(recording)
    fit = None
    if mass_g is not None:
        verdict = judge_track(track, recording, TrialMeta.from_recording(recording).to_dict(),
                              calibration).to_dict()
        fit, _ = judged_fit(arrays, mass_g=mass_g, recording_meta=recording.meta,
                            free_fall_cm=(recording.meta.get("sample") or {}).get("free_fall_cm"),
                            track_verdict=verdict)
        fit = fit_json(fit)
    return arrays, fit, path.name


def _from_trial(trial_id: str, args) -> tuple[dict, dict | None, str]:
    directory = data_dir(args)
    if not (directory / "index.sqlite").is_file():
        raise ValueError(f"{trial_id!r} is not a file and there is no trial store at {directory}")
    store = TrialStore(directory)
    track = store.read_track(trial_id, args.track_version)
    fit = None
    for summary in reversed(store.track_summaries(trial_id, "fits")):
        if summary.get("track_version") == track["version"]:
            fit = store.read_fit(trial_id, summary["version"])
            break
    if fit is None:
        meta = TrialMeta.from_dict(store.read_trial(trial_id)["meta"])
        if meta.projectile is not None:
            fit, _ = judged_fit(track, mass_g=meta.projectile.mass_g, g=meta.g_cm_s2,
                                track_verdict=track.get("verdict"))
            fit = fit_json(fit)
    return track, fit, f"trial {trial_id} track {track['version']}"


def plot_track(track: dict, fit: dict | None, title: str, out: Path) -> dict:
    """Write the four-panel figure (and residuals) to ``out``; return what was drawn."""
    valid = np.asarray(track["valid"], dtype=bool)
    impact = (fit or {}).get("impact")
    z_cm, origin = z_from_surface(track, impact)
    t_s = np.asarray(track["t_s"], dtype=float)
    v = np.asarray(track["v_cm_s"], dtype=float)
    a = np.asarray(track["a_cm_s2"], dtype=float)
    errors = {"z": track.get("z_err_cm"), "v": track.get("v_err_cm_s"), "a": track.get("a_err_cm_s2")}
    figure, axes = plt.subplots(3, 2, figsize=(10, 9), constrained_layout=True)
    panels = [(axes[0, 0], z_cm, errors["z"],
               "z [cm] " + ("(from the surface)" if origin == "surface" else "(from first frame)")),
              (axes[1, 0], v, errors["v"], "v [cm/s]"), (axes[2, 0], a, errors["a"], "a [cm/s²]")]
    for axis, values, err, label in panels:
        axis.plot(t_s[valid], values[valid], ".", ms=2, color="C0", label="track")
        if err is not None:
            err = np.asarray(err, dtype=float)
            axis.fill_between(t_s[valid], (values - err)[valid], (values + err)[valid],
                              color="C0", alpha=0.2, lw=0)
        axis.set_ylabel(label)
        axis.set_xlabel("t [s]")
        for key, name, colour in (("t_contact_s", "contact", "C3"), ("t_stop_s", "stop", "C2")):
            when = None if impact is None else impact.get(key)
            if when is not None:
                axis.axvline(when, color=colour, ls="--", lw=1, label=name)
    axes[0, 0].legend(loc="best", fontsize=8)
    drawn = {"z_origin": origin, "fit": fit is not None, "out": str(out)}
    speed_axis, residual_axis = axes[0, 1], axes[1, 1]
    if fit is not None and impact is not None:
        segment, _ = impact_segment(track, g=float(fit.get("g_cm_s2") or fitting.G_CM_S2))
        depth, speed = segment["depth_cm"], segment["speed_cm_s"]
        law = fit_params(fit)
        d1 = None if math.isinf(law["d1"]) else law["d1"]
        model = fitting.speed_at_depth(depth, law["v0"], m=fit["mass_g"], k=law["k"],
                                       d1=law["d1"],
                                       g=float(fit.get("g_cm_s2") or fitting.G_CM_S2),
                                       f0=law["f0"])
        speed_axis.plot(depth, speed, ".", ms=2, color="C0", label="data")
        order = np.argsort(depth)
        speed_axis.plot(depth[order], np.asarray(model)[order], "-", color="C1",
                        label=f"Eq. 2 fit: k = {law['k']:.4g} g/s², d1 = "
                              f"{'inf' if d1 is None else f'{d1:.3g}'} cm")
        residual_axis.axhline(0, color="k", lw=0.5)
        residual_axis.plot(depth, speed - model, ".", ms=2, color="C0")
        drawn["n_points"] = int(depth.size)
        drawn["status"] = fit.get("status")
        speed_axis.legend(loc="best", fontsize=8)
    else:
        speed_axis.text(0.5, 0.5, "no fit (projectile unknown)", ha="center",
                        transform=speed_axis.transAxes)
    speed_axis.set_xlabel("depth below the surface [cm]")
    speed_axis.set_ylabel("speed [cm/s]")
    residual_axis.set_xlabel("depth below the surface [cm]")
    residual_axis.set_ylabel("speed - fit [cm/s]")
    status = (fit or {}).get("status")
    axes[2, 1].axis("off")
    lines = [title, f"fit status: {status or '-'}"]
    lines += [f"{r['severity']}: {r['message']}" for r in (fit or {}).get("reasons") or []
              if r.get("severity") in ("warning", "failed")]
    axes[2, 1].text(0, 1, "\n".join(_wrap(line) for line in lines), va="top", fontsize=8)
    figure.suptitle(title)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=150)
    plt.close(figure)
    return drawn


def _wrap(text: str, width: int = 70) -> str:
    words, lines, line = text.split(), [], ""
    for word in words:
        if len(line) + len(word) + 1 > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return "\n".join([*lines, line])


def run(args: argparse.Namespace) -> int:

    target = Path(args.target)
    try:
        track, fit, title = (_from_file(target, args) if target.is_file()
                             else _from_trial(args.target, args))
    except (StoreError, ValueError, OSError, acquisition.RecordingFormatError) as error:
        return fail("plot", str(error), 1 if isinstance(error, StoreError) else 2)
    out = args.out or Path(f"{target.stem if target.is_file() else args.target}.png")
    if out.suffix.lower() not in (".png", ".pdf", ".svg"):
        return fail("plot", f"--out must end in .png, .pdf or .svg, got {out.name!r}")
    drawn = plot_track(track, fit, title, out)
    print(dumps(drawn) if args.json else f"wrote {out}")
    return 0
