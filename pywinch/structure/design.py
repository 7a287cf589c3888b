"""The residual design file: ``pywinch structure`` writes it, ``pywinch diagnose`` loads it.

Schema: docs/structure.md. Pure Python (json only): this is the one part of
:mod:`pywinch.structure` the diagnosis service imports, and the one reader of the file —
:func:`load_design` checks the schema and the design's internal consistency; the service's
:func:`pywinch.diagnosis.design.load_design` reads the file through it. The default
design, for the sensors of eq. 4.1, ships as package data
``pywinch/data/structure_design.json``; regenerate it with::

    pywinch structure --format json --output pywinch/data/structure_design.json
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pywinch.errors import Error
from pywinch.textfile import TextFileError, load_json

__all__ = [
    "SCHEMA",
    "SCHEMA_VERSION",
    "DesignError",
    "default_design_path",
    "design_text",
    "load_design",
    "validate_design",
]

SCHEMA = "pywinch-structure-design"
SCHEMA_VERSION = 2  # 2: residuals from the service's library, "library", "structural_best"
# (v2 additions, optional for readers: "conditions", residual "blind", "not_visible")

_RESIDUAL_KEYS = (
    "name",
    "generator",
    "residual_constraint",
    "thesis",
    "mso",
    "measurements",
    "derivatives",
    "faults",
    "causality",
    "computation",
)


class DesignError(Error, ValueError):
    """A design (or calibration) file that is missing, malformed or inconsistent."""


def default_design_path() -> Path:
    """The packaged design for the default sensor set."""
    return Path(__file__).resolve().parents[1] / "data" / "structure_design.json"


def validate_design(design: Any) -> None:
    """Check the structure and internal consistency of a design; raise DesignError."""
    if not isinstance(design, dict):
        raise DesignError("the design must be a JSON object")
    try:
        _validate(design)
    except (KeyError, IndexError, TypeError, AttributeError, ValueError) as exc:
        if isinstance(exc, DesignError):
            raise
        raise DesignError(f"not a well-formed design ({type(exc).__name__}: {exc})") from None


def _validate(design: dict[str, Any]) -> None:
    if design.get("schema") != SCHEMA or design.get("schema_version") != SCHEMA_VERSION:
        raise DesignError(
            f"not a {SCHEMA} v{SCHEMA_VERSION} file "
            f"(schema {design.get('schema')!r} v{design.get('schema_version')!r})"
        )
    faults = [f["name"] for f in design["faults"]]
    sensors = {s["name"] for s in design["sensors"]}
    for key in ("library", "structural_best"):
        if key not in design:
            raise DesignError(f"design lacks {key!r}")
    usable = {g["name"] for g in design["library"] if g["realised"]}
    for res in design["residuals"]:
        if res.get("name") not in usable or res.get("generator") != res.get("name"):
            raise DesignError(
                f"residual {res.get('name')!r} is not a realised generator of the library"
            )
    conditions = set(design.get("conditions", {}))
    _validate_selection(design, faults, sensors, "", conditions)
    _validate_selection(design["structural_best"], faults, sensors, "structural_best: ", conditions)


def _validate_selection(
    block: dict[str, Any], faults: list[str], sensors: set[str], where: str, conditions: set[str]
) -> None:
    residuals = block["residuals"]
    fsm = block["fault_signature_matrix"]
    im = block["isolability_matrix"]
    if len(fsm) != len(residuals) or any(len(row) != len(faults) for row in fsm):
        raise DesignError(f"{where}fault_signature_matrix is not residuals x faults")
    if len(im) != len(faults) or any(len(row) != len(faults) for row in im):
        raise DesignError(f"{where}isolability_matrix is not faults x faults")
    for res, row in zip(residuals, fsm, strict=True):
        missing = [k for k in _RESIDUAL_KEYS if k not in res]
        if missing:
            raise DesignError(f"{where}residual {res.get('name')!r} lacks {missing}")
        if [f for f, bit in zip(faults, row, strict=True) if bit] != res["faults"]:
            raise DesignError(f"{where}residual {res['name']}: faults disagree with the FSM row")
        unknown = set(res["measurements"]) - sensors
        if unknown or set(res["derivatives"]) != set(res["measurements"]):
            raise DesignError(f"{where}residual {res['name']}: measurements {sorted(unknown)}")
        for f, cs in res.get("blind", {}).items():  # optional: blind conditions (v2 addition)
            if f not in res["faults"] or not set(cs) <= conditions:
                raise DesignError(f"{where}residual {res['name']}: blind {f} {cs} not declared")
    for i in range(len(faults)):
        for j in range(len(faults)):
            sep = any(row[i] and not row[j] for row in fsm)
            if im[i][j] != (0 if sep else 1):
                raise DesignError(f"{where}isolability_matrix[{i}][{j}] disagrees with the FSM")


def design_text(design: dict[str, Any]) -> str:
    """The design as the file's text (what ``pywinch structure --format json`` writes)."""
    return json.dumps(design, indent=1) + "\n"


def load_design(path: str | Path | None = None) -> dict[str, Any]:
    """Load and validate a design file (default: the packaged one); a :class:`DesignError`
    that names the file says what is wrong with it."""
    source = Path(path) if path is not None else default_design_path()
    try:
        design: dict[str, Any] = load_json(source, "design file")
    except TextFileError as exc:
        raise DesignError(str(exc)) from None
    try:
        validate_design(design)
    except DesignError as exc:
        raise DesignError(f"{source}: {exc}") from None
    return design
