"""Everything ``pywinch structure`` reports, as one JSON-ready dict (the design file).

:func:`build_design` runs the analyses (:mod:`pywinch.structure.analysis`), checks the
diagnosis service's generator library against the model (:mod:`pywinch.structure.service`),
selects the design's residuals from that library and, for comparison, from all MSO sets
(the structural best, :mod:`pywinch.structure.selection`), and compares with the thesis
(:mod:`pywinch.structure.thesis`) for one sensor set. The result is deterministic (no
time stamps), so the packaged default can be regenerated and compared byte for byte.
"""

from __future__ import annotations

from typing import Any

from pywinch.structure.analysis import (
    CAUSALITIES,
    StructuralAnalysis,
    isolability_classes,
    isolability_from_fsm,
    non_isolable_pairs,
)
from pywinch.structure.conditions import CONDITIONS, blind_conditions, not_visible
from pywinch.structure.design import SCHEMA, SCHEMA_VERSION
from pywinch.structure.model import FAULTS
from pywinch.structure.selection import (
    THESIS_RESIDUAL_CONSTRAINTS,
    Residual,
    Selection,
    select_from_library,
    select_residuals,
)
from pywinch.structure.sensors import DEFAULT_SENSORS, Sensor
from pywinch.structure.service import LibraryGenerator, service_library
from pywinch.structure.thesis import FIGURE_4_8, THESIS_RESIDUALS, translate
from pywinch.structure.winch import winch_model

__all__ = ["build_design", "residual_name"]

REGENERATE = "pywinch structure --format json --output pywinch/data/structure_design.json"


def residual_name(constraint: str, taken: set[str]) -> str:
    """``r<k>`` for constraint C<k> (the thesis's convention), ``r_<name>`` otherwise;
    a letter suffix when the name is taken."""
    base = f"r{constraint[1:]}" if constraint.startswith("C") else f"r_{constraint}"
    name, letter = base, "b"
    while name in taken:
        name = base + letter
        letter = chr(ord(letter) + 1)
    taken.add(name)
    return name


def _residual_record(
    analysis: StructuralAnalysis,
    res: Residual,
    name: str,
    gain: dict[str, list[str]],
    generator: str | None,
) -> dict[str, Any]:
    model = analysis.model
    cons = [model.constraints[i].name for i in res.mso]
    red = model.constraints[res.residual_constraint].name
    if generator is not None and generator in THESIS_RESIDUALS:
        thesis: str | None = generator  # the service's generators are the thesis's eleven
    else:
        thesis = f"r{red[1:]}" if red in THESIS_RESIDUAL_CONSTRAINTS else None
    same = thesis is not None and set(translate(THESIS_RESIDUALS[thesis])) == set(cons)
    return {
        "name": name,
        "generator": generator,
        "residual_constraint": red,
        "equation": model.constraint(red).equation,
        "thesis": thesis,
        "same_set_as_thesis": same,
        "mso": cons,
        "measurements": list(res.derivatives),
        "derivatives": res.derivatives,
        "faults": [f for j, f in enumerate(analysis.faults) if (res.signature >> j) & 1],
        "causality": res.causality,
        "computation": [
            {"constraints": list(s.constraints), "solves": list(s.solves), "kind": s.kind}
            for s in res.steps
        ],
        "adds": gain,
        "blind": {f: list(cs) for f, cs in blind_conditions(generator).items()},
    }


def _thesis_comparison(analysis: StructuralAnalysis) -> list[dict[str, Any]]:
    model = analysis.model
    names = {c.name for c in model.constraints}
    rows = []
    for rname, cons in THESIS_RESIDUALS.items():
        ours = tuple(c for c in translate(cons) if c in names)
        idx = tuple(model.index(c) for c in ours)
        red = analysis.set_redundancy(idx) if idx else 0
        faults = analysis.plus_faults(idx) if red > 0 else []
        rows.append(
            {
                "name": rname,
                "thesis_constraints": list(cons),
                "constraints": list(ours),
                "redundancy": red,
                "structural_faults": faults,
                "figure_4_8": list(FIGURE_4_8[rname]),
                "claimed_not_structural": [f for f in FIGURE_4_8[rname] if f not in faults],
                "structural_not_claimed": [f for f in faults if f not in FIGURE_4_8[rname]],
            }
        )
    return rows


def _isolability_block(im: Any, faults: tuple[str, ...]) -> dict[str, Any]:
    return {
        "matrix": [[int(v) for v in row] for row in im],
        "classes": [list(c) for c in isolability_classes(im, faults)],
        "non_isolable": [list(p) for p in non_isolable_pairs(im, faults)],
    }


def _selection_block(
    analysis: StructuralAnalysis, selection: Selection, library: list[LibraryGenerator]
) -> dict[str, Any]:
    """The residuals of ``selection`` with their FSM and isolability. A library selection
    names its residuals by generator; otherwise they are named by the constraint they test
    and ``generator`` is the library generator with the same MSO set, if any."""
    taken: set[str] = set()
    same_set = {g.residual.mso: g.name for g in library if g.residual is not None}
    records = []
    for k, (res, gain) in enumerate(zip(selection.residuals, selection.gains, strict=True)):
        generator: str | None
        if selection.names:
            name = generator = selection.names[k]
        else:
            name = residual_name(analysis.model.constraints[res.residual_constraint].name, taken)
            generator = same_set.get(res.mso)
        records.append(_residual_record(analysis, res, name, gain, generator))
    fsm = analysis.fsm([r.mso for r in selection.residuals])
    iso = _isolability_block(selection.achieved_im, analysis.faults)
    dark = not_visible(
        analysis.faults,
        {r["name"]: r["faults"] for r in records},
        {r["name"]: r["blind"] for r in records},
    )
    return {
        "residuals": records,
        "not_visible": dark,
        "fault_signature_matrix": [[int(v) for v in row] for row in fsm],
        "isolability_matrix": iso["matrix"],
        "isolability_classes": iso["classes"],
        "non_isolable": iso["non_isolable"],
        "unmet": [p.split("|") for p in selection.uncovered],
    }


def _library_block(library: list[LibraryGenerator], faults: tuple[str, ...]) -> list[Any]:
    rows = []
    for g in library:
        res = g.residual
        rows.append(
            {
                "name": g.name,
                "description": g.description,
                "status": g.status,
                "constraints": list(g.constraints),
                "measurements": list(g.measurements),
                "mso": g.mso,
                "realised": res is not None,
                "faults": []
                if res is None
                else [f for j, f in enumerate(faults) if (res.signature >> j) & 1],
                "derivatives": {} if res is None else res.derivatives,
            }
        )
    return rows


def _beyond(
    better: dict[str, Any], worse: dict[str, Any], faults: tuple[str, ...]
) -> list[list[str]]:
    """Ordered pairs (and detections, ``[fi, "detect"]``) ``better`` achieves, ``worse`` not."""
    out: list[list[str]] = []
    detected_b = {f for r in better["residuals"] for f in r["faults"]}
    detected_w = {f for r in worse["residuals"] for f in r["faults"]}
    out += [[f, "detect"] for f in faults if f in detected_b and f not in detected_w]
    bad_b = {tuple(p) for p in better["non_isolable"]}
    out += [list(p) for p in worse["non_isolable"] if tuple(p) not in bad_b]
    return out


def analyse(
    sensors: tuple[Sensor, ...] = DEFAULT_SENSORS,
    max_derivative: int = 2,
    max_constraints: int = 26,
) -> tuple[StructuralAnalysis, dict[str, Any]]:
    """The structural analysis of the winch with ``sensors`` and its design (the report
    and the design file's content; ``pywinch structure``)."""
    analysis = StructuralAnalysis(winch_model(sensors))
    design = build_design(
        sensors, max_derivative=max_derivative, max_constraints=max_constraints, analysis=analysis
    )
    return analysis, design


def build_design(
    sensors: tuple[Sensor, ...] = DEFAULT_SENSORS,
    max_derivative: int = 2,
    max_constraints: int = 26,
    analysis: StructuralAnalysis | None = None,
) -> dict[str, Any]:
    """The complete report and residual design for a sensor set (see docs/structure.md)."""
    if analysis is None:
        analysis = StructuralAnalysis(winch_model(sensors))
    model = analysis.model
    faults = analysis.faults
    library = service_library(analysis, max_derivative)
    service = _selection_block(
        analysis,
        select_from_library(
            analysis, {g.name: g.residual for g in library if g.residual is not None}
        ),
        library,
    )
    best = _selection_block(
        analysis,
        select_residuals(analysis, max_derivative=max_derivative, max_constraints=max_constraints),
        library,
    )
    dm = analysis.dm
    fault_info = {f.name: f for f in FAULTS}
    thesis_rows = _thesis_comparison(analysis)
    claimed = [[int(f in r["figure_4_8"]) for f in faults] for r in thesis_rows]
    structural = [[int(f in r["structural_faults"]) for f in faults] for r in thesis_rows]
    import numpy as np  # local: keeps the module's import list short

    design: dict[str, Any] = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "regenerate": REGENERATE if sensors == DEFAULT_SENSORS else None,
        "sensors": [
            {
                "name": s.name,
                "measures": s.measures,
                "constraint": s.constraint,
                "fault": s.fault or None,
                "description": s.description,
            }
            for s in model.sensors
        ],
        "faults": [
            {
                "name": f,
                "kind": fault_info[f].kind,
                "target": fault_info[f].target,
                "component": fault_info[f].component,
                "description": fault_info[f].description,
                "constraint": model.fault_constraint(f),
            }
            for f in faults
        ],
        "faults_not_in_model": [f.name for f in FAULTS if f.name not in faults],
        "model": {
            "constraints": len(model.constraints),
            "unknowns": len(model.unknowns),
            "known": len(model.known),
            "redundancy": analysis.redundancy,
            "dm": {
                "over_determined": {
                    "constraints": len(dm.over_constraints),
                    "unknowns": len(dm.over_variables),
                },
                "just_determined": [
                    {"constraints": list(c), "unknowns": list(v)} for c, v in dm.just_blocks
                ],
                "under_determined": {
                    "constraints": list(dm.under_constraints),
                    "unknowns": list(dm.under_variables),
                },
            },
            "mso_count": len(analysis.msos),
            "mtes_count": len(analysis.mtes),
        },
        "detectability": {
            c: dict(zip(("detectable", "not_detectable"), analysis.detectability(c), strict=True))
            for c in CAUSALITIES
        },
        "model_isolability": {
            c: _isolability_block(analysis.isolability(c), faults) for c in CAUSALITIES
        },
        "causality": "der",
        "conditions": dict(CONDITIONS),
        "max_derivative": max_derivative,
        "max_constraints": max_constraints,
        "library": _library_block(library, faults),
        **service,
        "structural_best": {
            **best,
            "beyond_service": _beyond(best, service, faults),
        },
        "thesis": {
            "residuals": thesis_rows,
            "figure_4_8_isolability": _isolability_block(
                isolability_from_fsm(np.array(claimed, dtype=np.int64)), faults
            ),
            "structural_isolability": _isolability_block(
                isolability_from_fsm(np.array(structural, dtype=np.int64)), faults
            ),
        },
    }
    return design
