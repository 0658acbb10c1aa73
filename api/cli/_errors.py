"""How the commands report errors: text on stderr, or JSON on stdout under ``--json``.

Exit codes of every command: 0 done (warnings allowed), 1 some target
failed (its verdict is ``failed`` or it could not be processed), 2 usage or
input error (bad option, no store, unknown setting). Light on purpose (no
scientific imports): ``api.cli._main`` imports it before the command.
"""

from __future__ import annotations

import json
import re
import sys

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
"""The documented exit codes (see the module docstring)."""

FLAG_NAMES = {
    "frame_rate_hz": "--frame-rate", "camera.frame_rate_hz": "--frame-rate",
    "cm_per_px": "--cm-per-px", "camera.cm_per_px": "--cm-per-px",
    "stripe_pitch_cm": "--stripe-pitch", "camera.stripe_pitch_cm": "--stripe-pitch",
    "exposure_s": "--exposure", "n_frames": "--frames", "free_fall_cm": "--drop-height",
    "projectile.mass_g": "--mass-g", "mass_g": "--mass-g", "bit_depth": "--bit-depth",
    "trigger_timeout_s": "--trigger-timeout", "pre_trigger_frames": "--pre-trigger",
}
"""Python parameter names as the user types them on the command line."""

_NAME_RE = re.compile(r"`?\b(" + "|".join(re.escape(name) for name in
                                         sorted(FLAG_NAMES, key=len, reverse=True)) + r")\b`?")


def as_flags(message: str) -> str:
    """``message`` with Python parameter names (``frame_rate_hz``) replaced by flags (``--frame-rate``)."""
    return _NAME_RE.sub(lambda match: FLAG_NAMES[match.group(1)], str(message))


class _ErrorFormat:
    json = False


def set_json_errors(enabled: bool) -> None:
    """Report errors as JSON on stdout (``--json``) instead of text on stderr."""
    _ErrorFormat.json = bool(enabled)


def json_errors() -> bool:
    """Whether errors are being reported as JSON (``--json``)."""
    return _ErrorFormat.json


def fail(command: str, message: str, code: int = EXIT_USAGE) -> int:
    """Report an error and return ``code``.

    Text: ``impactlab <command>: error: <message>`` on stderr. Under
    ``--json``: ``{"error": {"command", "message", "exit_code"}}`` on stdout.
    Parameter names in ``message`` are spelled as flags (:func:`as_flags`).
    """
    message = as_flags(message)
    if _ErrorFormat.json:
        print(json.dumps({"error": {"command": command, "message": message, "exit_code": code}},
                         indent=2))
    else:
        print(f"impactlab {command}: error: {message}", file=sys.stderr)
    return code


