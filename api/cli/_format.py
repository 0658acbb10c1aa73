"""Output helpers shared by the workflow commands: JSON-safe values and tables."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from api.core import json_safe


def dumps(value: Any) -> str:
    """Strict JSON text of ``value`` (through ``api.core._jsonsafe.json_safe``: inf/NaN -> null)."""

    return json.dumps(json_safe(value), indent=2, allow_nan=False)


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
    """``value ± error`` (error omitted when unknown)."""
    text = format_number(value, digits)
    if error is None or not math.isfinite(float(error)):
        return text
    return f"{text} ± {format_number(error, 2)}"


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
