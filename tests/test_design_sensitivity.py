"""The design's residual selection accounts for sensitivity, not structure only.

A residual structurally redundant with another stays in the design when it sees a fault in
an operating condition where the other is blind (pywinch/structure/conditions.py): r39 sees
the bearing-2 y-probe bias (f13) when the winch holds (r38 sees it only through the cross
stiffness, zero with a ball at the bottom), r21 and r39 carry the bearing defects (the
relieved ball force is along the load line). Checked on the real plant: f13 at 20 LSB is
detected at hold, and f14 is detected sooner than with the structural-only set.
"""

from __future__ import annotations

import math

import pytest

from pywinch.dbc import default_dbc
from pywinch.diagnosis.design import DiagnosisDesign, load_calibration, load_design
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.replay import replay
from pywinch.diagnosis.session import DiagnosisSession
from pywinch.plant import FaultEvent, Scenario
from pywinch.structure.conditions import CONDITIONS, not_visible
from pywinch.structure.design import load_design as read_design_file
from tests.diagnosis_support import plant_frames


def _without(design: DiagnosisDesign, drop: tuple[str, ...]) -> DiagnosisDesign:
    keep = tuple(r for r in design.residuals if r not in drop)
    return DiagnosisDesign(
        keep,
        design.faults,
        {r: design.signatures[r] for r in keep},
        {r: design.constraints[r] for r in keep},
    )


def _first_alarm(design: DiagnosisDesign, sc: Scenario) -> tuple[float, tuple[str, ...]]:
    """Time of the first alarm after the fault's onset (inf: none) and its candidates."""
    onset = sc.faults[0].onset if sc.faults else 0.0
    session = DiagnosisSession(default_dbc(), design, load_calibration(), nominal_model())
    result = replay(session, plant_frames(sc))
    raised = [e for e in result.events if e.kind == "raised"]
    assert all(e.time > onset for e in raised), "an alarm before the onset"
    if not raised:
        return math.inf, ()
    return raised[0].time - onset, raised[0].isolation.candidates


def test_design_keeps_the_residuals_that_see_where_others_are_blind() -> None:
    data = read_design_file()
    names = [r["name"] for r in data["residuals"]]
    assert "r21" in names and "r39" in names
    assert data["conditions"] == CONDITIONS
    r38 = next(r for r in data["residuals"] if r["name"] == "r38")
    assert r38["blind"]["f13"] == ["balls_symmetric_about_load"]
    r39 = next(r for r in data["residuals"] if r["name"] == "r39")
    assert "f13|balls_symmetric_about_load" in r39["adds"]["detects_when"]
    # physically invisible at standstill with any residual of the library: viscous
    # friction (f2, f9) and the race defects (f5, f14)
    assert data["not_visible"] == {
        "f2": ["standstill"],
        "f5": ["standstill"],
        "f9": ["standstill"],
        "f14": ["standstill"],
    }
    sigs = {r["name"]: r["faults"] for r in data["residuals"]}
    blind = {r["name"]: r["blind"] for r in data["residuals"]}
    assert not_visible([f["name"] for f in data["faults"]], sigs, blind) == data["not_visible"]
    # without r39, f13 would be invisible whenever the balls sit symmetric about the load
    del sigs["r39"]
    assert not_visible(["f13"], sigs, blind) == {"f13": ["balls_symmetric_about_load"]}


def test_f13_of_20_lsb_is_detected_while_holding() -> None:
    """A 0.2 µm (20 LSB) bias of bearing 2's y probe at hold (22 kg at 8 m): the
    structural-only set (r38 alone) does not see it at this depth (its cross stiffness
    depends on where the balls sit: a metre deeper it does); the design does, naming f13."""
    sc = Scenario(
        name="f13_hold",
        duration=9.0,
        seed=517,
        profile={"kind": "hold"},
        params={"m_pl": 22.0, "z_init": 8.0},
        faults=[FaultEvent("f13", "offset", 0.2, 5.0)],
    )
    delay, candidates = _first_alarm(load_design(), sc)
    assert delay < 1.0
    assert "f13" in candidates
    old, _ = _first_alarm(_without(load_design(), ("r21", "r39")), sc)
    assert old == math.inf


@pytest.mark.slow
def test_f14_is_detected_sooner_than_with_the_structural_set() -> None:
    sc = Scenario(
        name="f14_lower",
        duration=11.0,
        seed=523,
        profile={"kind": "lower_hoist"},
        params={"m_pl": 15.0},
        faults=[FaultEvent("f14", "set", 0.5, 5.0)],
    )
    new, candidates = _first_alarm(load_design(), sc)
    old, _ = _first_alarm(_without(load_design(), ("r21", "r39")), sc)
    assert new < old
    assert "f14" in candidates
