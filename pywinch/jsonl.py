"""JSON lines: one record, one JSON object on one line (``--json`` of every command).

JSON has no NaN or infinity (Python's ``json`` writes the bare words ``NaN`` and
``Infinity``, which other JSON readers reject). A float that is not finite is written as
the string ``"NaN"``, ``"Infinity"`` or ``"-Infinity"`` instead, so every line stays valid
JSON and the value is still told apart from a missing one (``null``).
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any, TextIO

__all__ = ["json_safe", "print_json_record"]


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (also inside dicts, lists and tuples) replaced
    by its name as a string: ``"NaN"``, ``"Infinity"``, ``"-Infinity"``."""
    if isinstance(value, float) and not math.isfinite(value):
        if math.isnan(value):
            return "NaN"
        return "Infinity" if value > 0 else "-Infinity"
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def print_json_record(record: dict[str, Any], out: TextIO | None = None) -> None:
    """Print one record as one JSON object on one line (always valid JSON)."""
    stream = out if out is not None else sys.stdout
    try:
        text = json.dumps(record, separators=(",", ":"), sort_keys=False, allow_nan=False)
    except ValueError:  # a NaN or infinity somewhere: name it as a string
        text = json.dumps(json_safe(record), separators=(",", ":"), allow_nan=False)
    stream.write(text + "\n")
