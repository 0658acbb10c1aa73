"""Output helpers shared by the workflow commands: JSON-safe values and tables."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from api.core import json_flagged


def dumps(value: Any) -> str:
    """Strict JSON text of ``value``: inf/NaN are null, flagged in ``"nonfinite"``
    (:func:`api.core.json_flagged`, the rule of every JSON the application writes)."""

    return json.dumps(json_flagged(value), indent=2, allow_nan=False)


def format_number(value: float | None, digits: int = 4) -> str:
    """``value`` with ``digits`` significant digits; ``inf``/``None`` spelled out."""
    if value is None:
        return "-"
    number = float(value)
    if math.isnan(number):
        return "nan"
    if math.isinf(number):
        return "inf" if number > 0 else "-inf"
    return f"{number:.{digits}g}"


def format_with_error(value: float | None, error: float | None, digits: int = 4) -> str:
    """``value ± error`` (error omitted when unknown), the value never rounded coarser
    than the error's second significant digit."""
    if error is None or not math.isfinite(float(error)) or float(error) <= 0:
        return format_number(value, digits)
    if value is not None and math.isfinite(float(value)) and float(value) != 0:
        needed = math.floor(math.log10(abs(float(value)))) - math.floor(
            math.log10(float(error))) + 2
        text = f"{float(value):#.{max(1, min(needed, 15))}g}".rstrip(".")
    else:
        text = format_number(value, digits)
    return f"{text} ± {format_number(error, 2)}"


def verdict_cell(result: Mapping[str, Any]) -> str:
    """A table cell for a result's verdict: ``ok``, ``warning (codes)``, ``FAILED (codes)``."""
    status = result.get("status") or "-"
    codes = sorted({r["code"] for r in result.get("reasons") or []
                    if r.get("severity") in ("warning", "failed")})
    label = "FAILED" if status == "failed" else status
    return f"{label} ({', '.join(codes)})" if codes else label


def format_reasons(results: Sequence[Mapping[str, Any]]) -> str:
    """One line per warning or failure reason: ``target: severity: message``."""
    lines = []
    for result in results:
        for reason in result.get("reasons") or []:
            if reason.get("severity") in ("warning", "failed"):
                lines.append(f"{result.get('target')}: {reason['severity']}: {reason['message']}")
    return "\n".join(lines)


def exit_status(results: Sequence[Mapping[str, Any]]) -> int:
    """1 when any result's status is ``failed``, else 0 (the documented exit codes)."""
    return 1 if any(result.get("status") == "failed" for result in results) else 0


def format_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """A plain-text table with a header line; cells are ``str()`` of the values."""
    cells = [[str(row.get(column, "")) for column in columns] for row in rows]
    widths = [
        max([len(column)] + [len(line[index]) for line in cells])
        for index, column in enumerate(columns)
    ]
    def _line(values):
        return "  ".join(value.ljust(width) for value, width in zip(values, widths)).rstrip()

    lines = [_line(columns), _line(["-" * width for width in widths])]
    lines.extend(_line(line) for line in cells)
    return "\n".join(lines)
