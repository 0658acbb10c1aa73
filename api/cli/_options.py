"""Arguments shared by the workflow commands (data dir, track settings, output)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from pathlib import Path

import velocimetry
from api.core import Settings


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
    settings.update(parse_overrides(args.overrides))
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


def fail(command: str, message: str, code: int = 2) -> int:
    """Print ``impactlab <command>: error: <message>`` to stderr; return ``code``."""
    print(f"impactlab {command}: error: {message}", file=sys.stderr)
    return code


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
