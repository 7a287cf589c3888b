"""The thesis's own structural model (section 4.3, rebuilt in ``thesis_model.py``) and the
one-change variant of pywinch's model with the thesis's C18/C36: the figures
docs/structure.md section 7 quotes, each computed by the toolbox."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pywinch.structure.analysis import (
    StructuralAnalysis,
    isolability_classes,
    isolability_from_fsm,
    non_isolable_pairs,
)
from pywinch.structure.thesis import FIGURE_4_8, THESIS_RESIDUALS, translate
from pywinch.structure.thesis_model import (
    FAULT_PLACEMENT,
    THESIS_CONSTRAINTS,
    THESIS_UNKNOWNS,
    TRANSCRIPTION_FIXES,
    thesis_model,
    thesis_residual_set,
    winch_model_with_thesis_cage,
)
from pywinch.structure.winch import winch_model


@pytest.fixture(scope="module")
def thesis() -> StructuralAnalysis:
    return StructuralAnalysis(thesis_model())


def _sensitivity(analysis: StructuralAnalysis, constraints: tuple[str, ...]) -> list[str]:
    """Structural fault sensitivity of a residual of a constraint set: the faults in the
    set's over-determined part (none when the set has no redundancy)."""
    idx = tuple(analysis.model.index(c) for c in constraints)
    return analysis.plus_faults(idx) if analysis.set_redundancy(idx) else []


# ------------------------------------------------------------------ the declaration


def test_the_thesis_model_is_section_4_3_as_printed() -> None:
    names = [c.name for c in THESIS_CONSTRAINTS]
    expected = (
        [f"C{k}" for k in range(1, 42)]
        + [f"d{k}" for k in range(1, 17)]
        + [f"m{k}" for k in range(1, 14)]
    )
    assert names == expected  # zeta = {C1..C41, d1..d16, m1..m13}: 70 constraints
    assert len(THESIS_UNKNOWNS) == len(set(THESIS_UNKNOWNS)) == 59  # eq. 4.2
    model = thesis_model()
    assert len(model.constraints) == 73 and len(model.unknowns) == 62  # + fe1, fe6, fe15
    assert len(model.known) == 13
    # the thesis's own structure, not pywinch's: rigid gear, printed C28, electrical speed
    eq = {c.name: c.equation for c in model.constraints}
    assert eq["C12"] == "omega_d = omega_r/n"
    assert eq["C28"] == "T_Lm = (T_DL + F_SD*r_wh)/n"
    assert eq["d3"] == "omega_r = d/dt theta_r"
    assert "theta_r" in eq["C18"] and "theta_d" in eq["C36"]


def test_every_transcription_fix_is_applied_and_named() -> None:
    fixed = {c.fix for c in THESIS_CONSTRAINTS if c.fix}
    wheres = {f.where for f in TRANSCRIPTION_FIXES}
    assert fixed == wheres  # every fix is applied to a constraint, and named
    eq = {c.name: c.equation for c in thesis_model().constraints}
    assert eq["m12"] == "y_x_inn2 = x_inn2" and eq["m13"] == "y_y_inn2 = y_inn2 + f13"
    assert eq["C36"].startswith("theta_dcage") and "theta_dcage" in eq["C37"]
    assert eq["d10"] == "ddtheta_d = d/dt omega_d"


def test_each_fault_is_where_table_2_4_puts_its_variable() -> None:
    model = thesis_model()
    where = {f: model.fault_constraint(f) for f in model.faults}
    assert where == {
        "f1": "fe1",
        "f2": "C11",
        "f3": "m4",
        "f4": "m8",
        "f5": "C22",
        "f6": "fe6",
        "f7": "m9",
        "f8": "C29",
        "f9": "C30",
        "f10": "m7",
        "f11": "C31",
        "f12": "m11",
        "f13": "m13",
        "f14": "C40",
        "f15": "fe15",
    }
    for fe, users in {"fe1": ("C8", "C9"), "fe6": ("C20", "C21"), "fe15": ("C38", "C39")}.items():
        signal = model.incidence[model.index(fe)].unknowns[0]
        holders = [
            c.name
            for c, t in zip(model.constraints, model.incidence, strict=True)
            if signal in t.unknowns
        ]
        assert sorted(holders) == sorted((fe, *users))
        assert all(re.search(rf"\b{u}\b", FAULT_PLACEMENT["f" + fe[2:]][1]) for u in users)


# ------------------------------------------------------------------ the thesis's model


def test_thesis_model_redundancy_and_dm(thesis: StructuralAnalysis) -> None:
    assert thesis.redundancy == 11  # the thesis's 70 - 59 = 11 holds in its own model
    dm = thesis.dm
    assert not dm.under_constraints
    # C3, C4, C13 define only the complex vectors v_s, i_s, psi_s: just-determined
    assert sorted(c for block, _ in dm.just_blocks for c in block) == ["C13", "C3", "C4"]
    assert len(dm.over_constraints) - len(dm.over_variables) == 11


def test_thesis_model_detectability_and_isolability(thesis: StructuralAnalysis) -> None:
    for causality in ("mixed", "der", "int"):
        assert thesis.detectability(causality)[1] == [], causality  # all 15 detectable
    assert non_isolable_pairs(thesis.isolability("mixed"), thesis.faults) == []
    assert non_isolable_pairs(thesis.isolability("der"), thesis.faults) == [("f11", "f12")]
    im = thesis.isolability("int")
    classes = [c for c in isolability_classes(im, thesis.faults) if len(c) > 1]
    assert classes == [("f5", "f6"), ("f8", "f9", "f11"), ("f14", "f15")]
    assert len(non_isolable_pairs(im, thesis.faults)) == 23


def test_thesis_residuals_in_the_thesis_model(thesis: StructuralAnalysis) -> None:
    model = thesis.model
    sens = {r: _sensitivity(thesis, thesis_residual_set(r)) for r in THESIS_RESIDUALS}
    for r in THESIS_RESIDUALS:
        idx = tuple(model.index(c) for c in thesis_residual_set(r))
        assert thesis.set_redundancy(idx) == 1, r  # every one of the eleven is a residual
    assert sens["r7"] == ["f3"]
    assert sens["r8"] == sens["r9"] == ["f1", "f3", "f4"]
    assert sens["r11"] == ["f2", "f3", "f4", "f8", "f10", "f11", "f12"]
    assert sens["r12"] == ["f4", "f10"]
    assert sens["r20"] == sens["r21"] == ["f4", "f5", "f6", "f7"]
    assert sens["r30"] == ["f4", "f8", "f9", "f10", "f11", "f12"]
    assert sens["r33"] == ["f10", "f11", "f12"]
    assert sens["r38"] == sens["r39"] == ["f10", "f13", "f14", "f15"]
    impossible = {r: [f for f in FIGURE_4_8[r] if f not in sens[r]] for r in FIGURE_4_8}
    assert {r: v for r, v in impossible.items() if v} == {
        "r8": ["f2", "f8", "f9", "f11"],
        "r9": ["f2", "f8", "f9", "f11"],
        "r11": ["f9"],
        "r12": ["f2", "f8", "f9"],
        "r30": ["f2"],
        "r33": ["f2", "f8", "f9"],
    }
    # and Figure 4.8 misses no structural sensitivity
    assert all(f in FIGURE_4_8[r] for r in sens for f in sens[r])


def test_isolability_of_the_thesis_residuals_in_its_model(thesis: StructuralAnalysis) -> None:
    """What the eleven residuals isolate, structurally, in the thesis's own model, against
    what Figure 4.8 claims."""
    sens = [_sensitivity(thesis, thesis_residual_set(r)) for r in THESIS_RESIDUALS]
    im = isolability_from_fsm(np.array([[int(f in row) for f in thesis.faults] for row in sens]))
    structural = [c for c in isolability_classes(im, thesis.faults) if len(c) > 1]
    assert structural == [("f5", "f6", "f7"), ("f11", "f12"), ("f13", "f14", "f15")]
    pairs = set(non_isolable_pairs(im, thesis.faults))
    assert len(pairs) == 39
    assert {p for p in pairs if p[1] == "f4"} == {
        (f, "f4") for f in ("f1", "f2", "f5", "f6", "f7", "f8", "f9")
    }
    assert {p for p in pairs if p[1] == "f10"} == {
        (f, "f10") for f in ("f2", "f8", "f9", "f11", "f12", "f13", "f14", "f15")
    }
    assert not {p for p in pairs if p[0] in ("f4", "f10")}
    assert {p for p in pairs if p[0] in ("f2", "f8", "f9") and p[1] in ("f2", "f8", "f9")} == {
        ("f2", "f8"),
        ("f9", "f8"),
    }
    # the same sets in pywinch's model: r12 has no redundancy, r11 loses f11 and f12
    ours = StructuralAnalysis(winch_model())
    ours_sens = [
        _sensitivity(ours, tuple(c for c in translate(THESIS_RESIDUALS[r]) if c != "C12"))
        for r in THESIS_RESIDUALS
    ]
    ours_fsm = np.array([[int(f in row) for f in ours.faults] for row in ours_sens])
    ours_pairs = set(non_isolable_pairs(isolability_from_fsm(ours_fsm), ours.faults))
    assert len(ours_pairs) == 35 and ours_pairs < pairs
    assert pairs - ours_pairs == {("f2", "f11"), ("f2", "f12"), ("f8", "f11"), ("f8", "f12")}
    claimed = np.array([[int(f in FIGURE_4_8[r]) for f in thesis.faults] for r in FIGURE_4_8])
    figure = isolability_from_fsm(claimed)
    assert len(non_isolable_pairs(figure, thesis.faults)) == 38
    assert [c for c in isolability_classes(figure, thesis.faults) if len(c) > 1] == [
        ("f2", "f8", "f9"),
        ("f5", "f6", "f7"),
        ("f13", "f14", "f15"),
    ]


@pytest.mark.slow
def test_thesis_model_mso_count(thesis: StructuralAnalysis) -> None:
    assert len(thesis.msos) == 373355  # 4-6 min: the toolbox's MSO enumeration


# ------------------------------------------------------------------ C18/C36 alone


def test_thesis_cage_angles_change_the_incidence_not_the_isolability() -> None:
    ours = StructuralAnalysis(winch_model())
    switched = StructuralAnalysis(winch_model_with_thesis_cage())
    inc = {
        name: {
            c.name: set(t.unknowns)
            for c, t in zip(a.model.constraints, a.model.incidence, strict=True)
        }
        for name, a in (("ours", ours), ("switched", switched))
    }
    differ = {c for c in inc["ours"] if inc["ours"][c] != inc["switched"][c]}
    assert differ == {"C18", "C36"}
    assert inc["ours"]["C18"] == {"theta_cage1", "theta_inn"}
    assert inc["switched"]["C18"] == {"theta_cage1", "theta_r"}
    assert switched.redundancy == ours.redundancy == 10
    for causality in ("mixed", "der", "int"):
        assert np.array_equal(switched.isolability(causality), ours.isolability(causality))


@pytest.mark.slow
def test_thesis_cage_angles_change_the_mso_count() -> None:
    assert len(StructuralAnalysis(winch_model_with_thesis_cage()).msos) == 118996
    assert len(StructuralAnalysis(winch_model()).msos) == 95466
