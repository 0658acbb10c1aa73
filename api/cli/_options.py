"""Arguments shared by the workflow commands (data dir, track settings, output).

How errors are reported and the exit codes are in ``api.cli._errors``.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
from collections.abc import Iterable
from pathlib import Path

import velocimetry
from api.core import Catalogue, Settings, load_catalogue

from ._errors import (EXIT_FAILED, EXIT_OK, EXIT_USAGE, FLAG_NAMES, as_flags, fail,
                      set_json_errors)

__all__ = ["EXIT_FAILED", "EXIT_OK", "EXIT_USAGE", "FLAG_NAMES", "as_flags", "fail",
           "set_json_errors"]  # re-exported for the command modules


def add_data_dir(parser: argparse.ArgumentParser, default_help: str | None = None) -> None:
    parser.add_argument(
        "--data-dir", type=Path, default=None,
        help=default_help or "trial store directory (default: $IMPACTLAB_DATA_DIR or ./impactlab-data)",
    )


def data_dir(args: argparse.Namespace) -> Path:
    """``--data-dir``, else the service setting (IMPACTLAB_DATA_DIR, ./impactlab-data)."""
    if args.data_dir is not None:
        return Path(args.data_dir)

    return Path(Settings.from_env().data_dir)


def add_catalogue(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--catalogue", type=Path, default=None, metavar="FILE",
                        help="lab materials catalogue (TOML or JSON) beside the paper's "
                             "(default: $IMPACTLAB_CATALOGUE)")


def lab_catalogue(args: argparse.Namespace) -> Catalogue:
    """``--catalogue``, else ``$IMPACTLAB_CATALOGUE``, else the paper's materials alone."""
    path = getattr(args, "catalogue", None) or os.environ.get("IMPACTLAB_CATALOGUE") or None
    return load_catalogue(path)


def add_track_settings(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--preset", default=None,
        help="velocimetry preset (fast, balanced, accurate; default: velocimetry's)",
    )
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="a velocimetry.track setting, field by field (repeatable; JSON values)",
    )


def track_settings(args: argparse.Namespace) -> dict:
    """``{"preset": ..., **overrides}`` from ``--preset`` and ``--set`` (ValueError if bad)."""

    settings = {}
    if args.preset is not None:

        presets = getattr(velocimetry, "PRESETS", None)
        if presets is not None and args.preset not in presets:
            raise ValueError(f"unknown --preset {args.preset!r}; one of {sorted(presets)}")
        settings["preset"] = args.preset
    overrides = parse_overrides(args.overrides)
    known = known_track_settings()
    unknown = sorted(set(overrides) - set(known))
    if unknown:
        raise ValueError(f"unknown `--set` setting {', '.join(map(repr, unknown))}; known: "
                         f"{', '.join(known)}")
    settings.update(overrides)
    return settings


def add_targets(parser: argparse.ArgumentParser) -> None:
    """TARGET... (recording files or trial ids), --data-dir, track settings, --cm-per-px."""
    parser.add_argument("targets", nargs="+", metavar="TARGET",
                        help="recording file (HDF5, TIFF, ...) or trial id in --data-dir")
    add_data_dir(parser)
    add_track_settings(parser)
    parser.add_argument("--cm-per-px", type=float, default=None,
                        help="files: scale for recordings without calibration [cm/px]")


def add_json(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print JSON (for scripts)")


def known_track_settings() -> list[str]:
    """The settings ``--set`` accepts: every preset field and ``velocimetry.track``'s keywords."""
    names = set()
    for preset in getattr(velocimetry, "PRESETS", {}).values():
        names.update(preset)
    parameters = inspect.signature(velocimetry.track).parameters
    names.update(name for name, p in parameters.items() if p.kind is p.KEYWORD_ONLY)
    names -= {"frame_interval_s", "timestamps_s", "cm_per_px", "stripe_pitch_cm", "progress",
              "preset"}
    return sorted(names)


def parse_overrides(pairs: Iterable[str]) -> dict:
    """``["window_px=32", "subpixel=true"]`` -> ``{"window_px": 32, "subpixel": True}``.

    Values are read as JSON when they parse (numbers, true/false, null, lists),
    else kept as strings.
    """
    overrides = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"`--set` takes key=value, got {pair!r}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        overrides[key] = value
    return overrides
