"""The residual design: the packaged file is current, valid, realisable, kept out of the
service's import path, and the CLI that writes it behaves; the service's runtime generators
(pywinch/diagnosis/residuals.py) are MSO sets of the declaration, read exactly the sensors of
their sets, need the derivatives the structure says, and carry the design's signatures."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from pywinch.cli.main import main
from pywinch.diagnosis.residuals import GENERATORS
from pywinch.structure.analysis import StructuralAnalysis
from pywinch.structure.design import DesignError, default_design_path, load_design, validate_design
from pywinch.structure.winch import winch_model


@pytest.fixture(scope="module")
def analysis() -> StructuralAnalysis:
    return StructuralAnalysis(winch_model())  # MSO enumeration (~10 s) once per module


@pytest.fixture(scope="module")
def fresh(analysis: StructuralAnalysis) -> dict[str, Any]:
    from pywinch.structure.designer import build_design

    design: dict[str, Any] = json.loads(json.dumps(build_design(analysis=analysis)))
    return design


def test_packaged_design_is_regenerated_identically(fresh: dict[str, Any]) -> None:
    """Fails when the declaration or the selection changed without regenerating:
    pywinch structure --format json --output pywinch/data/structure_design.json"""
    packaged = json.loads(default_design_path().read_text(encoding="utf-8"))
    assert packaged == fresh


def test_packaged_design_validates() -> None:
    design = load_design()
    assert [s["name"] for s in design["sensors"]] == [
        "v_a",
        "v_b",
        "v_c",
        "i_a",
        "i_b",
        "i_c",
        "theta_d",
        "theta_r",
        "x_inn",
        "y_inn",
        "z_pl",
        "x_inn2",
        "y_inn2",
    ]
    assert design["causality"] == "der" and design["max_derivative"] == 2
    broken = json.loads(json.dumps(design))
    broken["fault_signature_matrix"][0][0] ^= 1
    with pytest.raises(DesignError):
        validate_design(broken)


def test_fault_signature_matrix_of_the_chosen_set() -> None:
    """The service's library (11 generators) reaches its best isolability with 8 of them,
    in pick order; r21 and r39 follow, structurally redundant (each bearing's x and y
    equations see the same faults) but seeing what r20, r38 are blind to in some operating
    condition (pywinch/structure/conditions.py: f13 through r38's cross stiffness vanishes
    with a ball at the bottom, i.e. when the winch holds). r8 adds nothing r9 and r7 do
    not (its f3 is r7's)."""
    design = load_design()
    fsm = {r["name"]: r["faults"] for r in design["residuals"]}
    assert fsm == {
        "r20": ["f4", "f5", "f6", "f7"],
        "r38": ["f10", "f13", "f14", "f15"],
        "r30": ["f4", "f8", "f9", "f10", "f12"],
        "r7": ["f3"],
        "r33": ["f10", "f11", "f12"],
        "r12": ["f2", "f3", "f4", "f8", "f10"],
        "r11": ["f2", "f3", "f4", "f9", "f10", "f12"],
        "r9": ["f1", "f4"],
        "r21": ["f4", "f5", "f6", "f7"],
        "r39": ["f10", "f13", "f14", "f15"],
    }
    assert [r["name"] for r in design["residuals"]][-2:] == ["r39", "r21"]
    assert all(r["generator"] == r["name"] for r in design["residuals"])
    # Every fault is detected; each bearing's three faults (defect, unbalance, probe) stay
    # one class: every library residual of a bearing uses both of its fault equations and
    # both probes (the structural best separates them with r20b/r20c, r38b/r38c).
    assert [c for c in design["isolability_classes"] if len(c) > 1] == [
        ["f5", "f6", "f7"],
        ["f13", "f14", "f15"],
    ]
    assert design["non_isolable"] == [
        ["f1", "f4"],  # every stator residual uses the rotor encoder for ω_e
        ["f2", "f3"],  # the rotor balance needs T_em from i_a
        ["f2", "f4"],
        ["f2", "f10"],
        ["f5", "f4"],  # r20/r21 use θ_r for the cage angle
        ["f5", "f6"],
        ["f5", "f7"],
        ["f6", "f4"],
        ["f6", "f5"],
        ["f6", "f7"],
        ["f7", "f4"],
        ["f7", "f5"],
        ["f7", "f6"],
        ["f8", "f4"],
        ["f8", "f10"],
        ["f9", "f4"],
        ["f9", "f10"],
        ["f9", "f12"],  # impossible in derivative causality
        ["f11", "f10"],
        ["f11", "f12"],  # impossible in derivative causality
        ["f12", "f10"],
        ["f13", "f10"],  # r38/r39 use θ_d for the cage angle
        ["f13", "f14"],
        ["f13", "f15"],
        ["f14", "f10"],
        ["f14", "f13"],
        ["f14", "f15"],
        ["f15", "f10"],
        ["f15", "f13"],
        ["f15", "f14"],
    ]
    gone = [p for p in design["non_isolable"] if p not in (["f9", "f12"], ["f11", "f12"])]
    assert design["unmet"] == gone  # the rest a richer library could separate
    r33 = fsm_record(design, "r33")
    assert r33["thesis"] == "r33" and r33["same_set_as_thesis"]
    assert r33["derivatives"] == {"theta_d": 1, "z_pl": 2}


def fsm_record(design: dict[str, Any], name: str) -> dict[str, Any]:
    record: dict[str, Any] = next(r for r in design["residuals"] if r["name"] == name)
    return record


def test_no_smaller_subset_of_the_library_reaches_the_same_isolability_and_visibility() -> None:
    """Minimal for what it must reach: the library's isolability, and every fault seen in
    every operating condition where some library residual sees it. Structure alone needs
    8 residuals (no subset of 7 isolates as well); the conditions need the design's 10."""
    from pywinch.structure.conditions import blind_conditions, not_visible

    design = load_design()
    faults = [f["name"] for f in design["faults"]]
    library = {g["name"]: set(g["faults"]) for g in design["library"] if g["realised"]}
    blind = {name: blind_conditions(name) for name in library}

    def im(sigs: list[set[str]]) -> set[tuple[str, str]]:
        return {
            (a, b) for a in faults for b in faults if not any(a in s and b not in s for s in sigs)
        }

    def dark(names: tuple[str, ...]) -> dict[str, list[str]]:
        return not_visible(faults, {n: library[n] for n in names}, blind)

    best = im(list(library.values()))
    seen = dark(tuple(library))
    chosen = tuple(r["name"] for r in design["residuals"])
    assert im([library[n] for n in chosen]) == best and dark(chosen) == seen
    for k in range(1, len(chosen)):
        for subset in itertools.combinations(library, k):
            same = im([library[n] for n in subset]) == best
            assert not (same and dark(subset) == seen)
            assert not same or k >= 8


def test_structural_best_and_what_the_library_leaves_unisolated() -> None:
    """The unrestricted selection (any MSO set, <= 2 derivatives, <= 26 constraints)."""
    design = load_design()
    best = design["structural_best"]
    fsm = {r["name"]: r["faults"] for r in best["residuals"]}
    assert fsm == {
        "r30": ["f4", "f8", "f9", "f10", "f12"],
        "r33": ["f10", "f11", "f12"],
        "r11": ["f1", "f2", "f4", "f8", "f10"],
        "r20": ["f1", "f3", "f5", "f6", "f7"],
        "r38": ["f13", "f14", "f15"],
        "r20b": ["f4", "f5", "f7"],
        "r20c": ["f4", "f6", "f7"],
        "r38b": ["f10", "f13", "f14"],
        "r38c": ["f10", "f13", "f15"],
        "r11b": ["f2", "f3", "f4", "f9", "f10", "f12"],
        "r11c": ["f1", "f2", "f3", "f8", "f10"],
    }
    # r30, r33 and r11b are the service's r30, r33, r11; the rest it does not have
    assert {r["name"]: r["generator"] for r in best["residuals"] if r["generator"]} == {
        "r30": "r30",
        "r33": "r33",
        "r11b": "r11",
    }
    assert all(len(c) == 1 for c in best["isolability_classes"])
    assert best["non_isolable"] == [
        ["f2", "f10"],
        ["f5", "f7"],
        ["f6", "f7"],
        ["f8", "f10"],
        ["f9", "f4"],
        ["f9", "f10"],
        ["f9", "f12"],
        ["f11", "f10"],
        ["f11", "f12"],
        ["f12", "f10"],
        ["f14", "f13"],
        ["f15", "f13"],
    ]
    # what the service's library leaves unisolated that a richer library would isolate
    assert best["beyond_service"] == [
        ["f1", "f4"],
        ["f2", "f3"],
        ["f2", "f4"],
        ["f5", "f4"],
        ["f5", "f6"],
        ["f6", "f4"],
        ["f6", "f5"],
        ["f7", "f4"],
        ["f7", "f5"],
        ["f7", "f6"],
        ["f8", "f4"],
        ["f13", "f10"],
        ["f13", "f14"],
        ["f13", "f15"],
        ["f14", "f10"],
        ["f14", "f15"],
        ["f15", "f10"],
        ["f15", "f14"],
    ]
    assert all(p in design["non_isolable"] for p in best["non_isolable"])
    assert best["beyond_service"] == [
        p for p in design["non_isolable"] if p not in best["non_isolable"]
    ]


# ------------------------------------------------------------------ the service's generators


def _indices(analysis: StructuralAnalysis, constraints: frozenset[str]) -> tuple[int, ...]:
    return tuple(sorted(analysis.model.index(c) for c in constraints))  # KeyError: undeclared


def test_every_runtime_generator_is_an_mso_of_the_declaration(
    analysis: StructuralAnalysis,
) -> None:
    from pywinch.structure.service import is_mso

    msos = set(analysis.msos)
    for name, gen in GENERATORS.items():
        idx = _indices(analysis, gen.constraints)
        assert idx in msos, name
        assert is_mso(analysis, idx), name  # redundancy 1, every proper subset 0


def test_runtime_generators_read_exactly_the_sensors_of_their_sets() -> None:
    from pywinch.structure.sensors import DEFAULT_SENSORS

    model = winch_model()
    for name, gen in GENERATORS.items():
        known = {k for c in gen.constraints for k in model.incidence[model.index(c)].known}
        assert {model.measurement_of(k).name for k in known} == set(gen.measurements), name
        sensors = {s.constraint for s in DEFAULT_SENSORS if s.name in gen.measurements}
        assert {c for c in gen.constraints if model.constraint(c).kind == "measurement"} == (
            sensors
        ), name


def _runtime_orders(name: str) -> dict[str, int]:
    """Per measurement, the highest derivative order the runtime terms apply to a signal
    that depends on it (dependencies found by perturbing one measurement at a time)."""
    import numpy as np

    from pywinch.diagnosis.model import nominal_model
    from pywinch.diagnosis.residuals import algebraic_signals

    gen = GENERATORS[name]
    model = nominal_model()
    rng = np.random.default_rng(1)
    meas = {m: rng.uniform(0.5, 1.5, 8) for m in gen.measurements}  # µm for probes: contact
    base = algebraic_signals(meas, model)
    orders: dict[str, int] = {}
    for m in gen.measurements:
        bumped = algebraic_signals({**meas, m: meas[m] + 0.1}, model)
        for term in gen.terms(model):
            if not np.array_equal(base[term.signal], bumped[term.signal]):
                orders[m] = max(orders.get(m, 0), term.order)
    return dict(sorted(orders.items()))


def test_runtime_generators_are_realisable_with_the_runtime_derivatives(
    analysis: StructuralAnalysis,
) -> None:
    """The realised structural generator of each set needs <= 2 derivatives, and exactly
    the derivative orders of the runtime computation (r33's θ_d' is a backward difference
    inside a signal, so its runtime order is counted through d(δ/L)/dt)."""
    from pywinch.structure.selection import realise

    for name, gen in GENERATORS.items():
        res = realise(analysis, _indices(analysis, gen.constraints), max_derivative=2)
        assert res is not None, f"{name}: not realisable in derivative causality"
        assert max(res.derivatives.values()) <= 2
        assert res.derivatives == _runtime_orders(name), name


def test_runtime_signatures_equal_the_shipped_design(analysis: StructuralAnalysis) -> None:
    design = load_design()
    library = {g["name"]: g for g in design["library"]}
    assert list(library) == list(GENERATORS)
    for name, gen in GENERATORS.items():
        mask = analysis.signature(_indices(analysis, gen.constraints))
        faults = [f for j, f in enumerate(analysis.faults) if (mask >> j) & 1]
        assert library[name]["faults"] == faults and library[name]["status"] == "usable"
        assert library[name]["constraints"] == [
            c.name for c in analysis.model.constraints if c.name in gen.constraints
        ]
    for r in design["residuals"]:
        assert r["name"] in GENERATORS
        assert set(r["mso"]) == set(GENERATORS[r["name"]].constraints)
        assert r["faults"] == library[r["name"]]["faults"]


def test_the_service_loads_the_shipped_design() -> None:
    from pywinch.diagnosis.design import load_design as service_load_design

    design = load_design()
    loaded = service_load_design()
    assert loaded.residuals == tuple(r["name"] for r in design["residuals"])
    assert loaded.signatures == {r["name"]: frozenset(r["faults"]) for r in design["residuals"]}
    assert loaded.fsm_rows() == design["fault_signature_matrix"]


def test_every_residual_computation_uses_exactly_its_constraints() -> None:
    """Ties each runtime residual to the declaration: its computation solves every
    unknown of its MSO once, from constraints of the MSO only, in an order where each
    step's inputs are known, and its measurements are the MSO's known variables."""
    model = winch_model()
    design = load_design()
    for r in design["residuals"] + design["structural_best"]["residuals"]:
        mso = set(r["mso"])
        assert r["residual_constraint"] in mso
        unknowns = {u for c in mso for u in model.incidence[model.index(c)].unknowns}
        known_now: set[str] = set()
        used = {r["residual_constraint"]}
        for step in r["computation"]:
            assert set(step["constraints"]) <= mso and not set(step["constraints"]) & used
            used |= set(step["constraints"])
            for c in step["constraints"]:
                needs = set(model.incidence[model.index(c)].unknowns) - set(step["solves"])
                constraint = model.constraint(c)
                if step["kind"] == "derivative":
                    needs = {constraint.state}
                assert needs <= known_now, (r["name"], c, needs - known_now)
            assert not set(step["solves"]) & known_now
            known_now |= set(step["solves"])
        assert used == mso and known_now == unknowns, r["name"]
        measured = {
            model.measurement_of(k).name for c in mso for k in model.incidence[model.index(c)].known
        }
        assert set(r["measurements"]) == measured
        assert max(r["derivatives"].values()) <= design["max_derivative"]


def test_service_import_path_does_not_load_the_toolbox() -> None:
    code = (
        "import sys, pywinch.cli.main, pywinch.structure.design as d; d.load_design(); "
        "bad = [m for m in sys.modules if m.split('.')[0] in "
        "('faultdiagnosistoolbox', 'matplotlib', 'sympy')]; "
        "assert not bad, bad"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_cli_rejects_unknown_sensor_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["structure", "--sensors", "+bogus"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pywinch structure: error: unknown sensor 'bogus'")
    assert len(err.strip().splitlines()) == 1


def test_cli_what_if_json_and_plots(tmp_path: Path) -> None:
    out = tmp_path / "design.json"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pywinch",
            "structure",
            "--sensors",
            "i_a,i_b,i_c,theta_r",
            "--format",
            "json",
            "--output",
            str(out),
            "--plot",
            str(tmp_path / "plots"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    design = json.loads(out.read_text())
    validate_design(design)
    assert design["model"]["redundancy"] == 2 and design["regenerate"] is None
    assert [r["faults"] for r in design["residuals"]] == [["f3"]]
    assert design["residuals"][0]["name"] == "r7"
    assert [r["name"] for r in design["structural_best"]["residuals"]] == ["r7"]
    assert [g["name"] for g in design["library"] if g["status"] == "usable"] == ["r7"]
    for png in (
        "dm.png",
        "isolability_model_der.png",
        "isolability_residuals.png",
        "isolability_structural_best.png",
    ):
        assert (tmp_path / "plots" / png).read_bytes()[:4] == b"\x89PNG"
    md = subprocess.run(
        [
            sys.executable,
            "-m",
            "pywinch",
            "structure",
            "--sensors",
            "i_a,i_b,i_c,theta_r",
            "--format",
            "md",
            "--causality",
            "mixed",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert md.returncode == 0 and "| r7 | C7 |" in md.stdout
