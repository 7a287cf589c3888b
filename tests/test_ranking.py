"""Quantitative isolation on the real plant, on the cases where the binary rule fails:
small encoder biases (f4, f10) came out "isolated: f8" and a depth bias (f12) "isolated:
f11". The ranking must keep the true fault and never name a wrong single one. Profiles,
payloads, seeds and sizes are not the sensitivity table's training grid."""

from __future__ import annotations

import numpy as np
import pytest

from pywinch.dbc import default_dbc
from pywinch.diagnosis.design import load_calibration, load_design
from pywinch.diagnosis.isolation import structural_candidates
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.ranking import Evidence, Ranking, evidence, rank
from pywinch.diagnosis.replay import replay
from pywinch.diagnosis.sensitivity import RegressorBank, load_sensitivity
from pywinch.diagnosis.session import DiagnosisSession
from pywinch.plant import FaultEvent, Scenario
from tests.diagnosis_support import plant_frames

LSB_THETA_R = 2.3968449810713143e-05
LSB_THETA_D = 5.992112452678286e-06


def diagnose_run(
    sc: Scenario, horizon: float = 3.0
) -> tuple[Ranking | None, tuple[str, ...], Evidence | None]:
    """Replay the run; rank the structural candidates of the fired set on the evidence
    from 0.2 s after the first alarm (the filters' step transients settled) to ``horizon``
    s after it; also the evidence. (None, (), None) if nothing fired."""
    design, cal, table = load_design(), load_calibration(), load_sensitivity()
    model = nominal_model({"m_pl": sc.params.get("m_pl", 20.0)})
    session = DiagnosisSession(default_dbc(), design, cal, model, record=True)
    session.diag.capture = True
    result = replay(session, plant_frames(sc))
    raised = [e for e in result.events if e.kind == "raised"]
    if not raised:
        return None, (), None
    t_a = raised[0].time
    diag = session.diag
    fired = set().union(*(e.residuals for e in result.events if e.kind in ("raised", "updated")))
    candidates = structural_candidates(fired, design.signatures, design.faults)
    meas = {k: np.concatenate([b[k] for b in diag.captured]) for k in diag.captured[0]}
    pairs = [p for p in table.pairs() if p[0] in diag.residuals]
    regs = RegressorBank(pairs, diag.dt, cal.window).push(meas, model)
    t = np.array([w.time for w in diag.windows])
    sel = (t > t_a + 0.2) & (t <= t_a + horizon)
    raw = {r: np.array([w.raw.get(r, np.nan) for w in diag.windows])[sel] for r in diag.residuals}
    ev = evidence(t[sel], raw, {p: v[: len(t)][sel] for p, v in regs.items()}, cal)
    assert ev is not None
    return rank(ev, table, cal, candidates), candidates, ev


def scenario(
    name: str, fault: FaultEvent, profile: dict[str, object], m_pl: float, seed: int
) -> Scenario:
    return Scenario(
        name=name,
        duration=fault.onset + 4.0,
        seed=seed,
        profile=profile,
        params={"m_pl": m_pl, "z_init": 7.0},
        faults=[fault],
    )


CASES = [
    (
        "f4",
        FaultEvent("f4", "offset", 20 * LSB_THETA_R / 3, 5.0),
        {"kind": "constant_speed", "speed": 0.4},
        22.0,
        611,
    ),
    ("f4", FaultEvent("f4", "offset", 2 * LSB_THETA_R * 3, 5.0), {"kind": "hold"}, 33.0, 612),
    (
        "f10",
        FaultEvent("f10", "offset", 20 * LSB_THETA_D / 3, 5.0),
        {"kind": "constant_speed", "speed": -0.25},
        18.0,
        613,
    ),
    ("f10", FaultEvent("f10", "offset", 2 * LSB_THETA_D * 4, 5.0), {"kind": "hold"}, 27.0, 614),
    ("f12", FaultEvent("f12", "offset", 30e-6, 5.0), {"kind": "hold"}, 16.0, 615),
]


@pytest.mark.slow
@pytest.mark.parametrize(("true", "fault", "profile", "m_pl", "seed"), CASES)
def test_small_biases_never_come_out_as_a_wrong_single_fault(
    true: str, fault: FaultEvent, profile: dict[str, object], m_pl: float, seed: int
) -> None:
    ranking, candidates, _ = diagnose_run(scenario(f"{true}_{seed}", fault, profile, m_pl, seed))
    if ranking is None:
        return  # not detected: nothing claimed (detection is tested elsewhere)
    assert true in candidates
    assert ranking.outcome != "isolated" or ranking.ranked == (true,), ranking.ranked
    if ranking.outcome != "unexplained":
        assert true in ranking.ranked
