"""Fault size estimation on the real plant (profiles, payloads and seeds not in the table's
training grid): θ̂ ± 2σ in the fault's own unit, and the trend of a ramp."""

from __future__ import annotations

import numpy as np
import pytest

from pywinch.dbc import default_dbc
from pywinch.diagnosis.design import load_calibration, load_design
from pywinch.diagnosis.estimation import Estimate, estimate
from pywinch.diagnosis.isolation import Isolation
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.replay import replay
from pywinch.diagnosis.sensitivity import load_sensitivity
from pywinch.diagnosis.session import DiagnosisSession
from pywinch.plant import FaultEvent, Scenario
from tests.diagnosis_support import plant_frames
from tests.test_ranking import diagnose_run, scenario


def _estimate(
    fault: FaultEvent, profile: dict[str, object], m_pl: float, seed: int
) -> tuple[str, Estimate]:
    ranking, _, ev = diagnose_run(scenario(f"{fault.fault}_{seed}", fault, profile, m_pl, seed))
    assert ranking is not None and ev is not None and ranking.leading is not None
    f = ranking.leading
    fit = ranking.fits[f]
    est = estimate(
        fit, load_sensitivity().faults[f], nominal_model(), float(ev.time[-1] - ev.time.mean())
    )
    return ranking.outcome, est


def test_stator_resistance_full_is_isolated_with_its_size() -> None:
    """f1 (R_s 5.2 → 15.6 Ω) hoisting 26 kg: isolated, R_s within ±20 % of 15.6 Ω."""
    outcome, est = _estimate(
        FaultEvent("f1", "set", 15.6, 5.0), {"kind": "constant_speed", "speed": -0.35}, 26.0, 617
    )
    assert outcome == "isolated" and est.fault == "f1"
    assert est.absolute == pytest.approx(15.6, rel=0.2)
    assert est.two_sigma < 0.2 * 15.6
    assert "R_s" in est.text()


@pytest.mark.slow
def test_current_bias_is_estimated_in_milliamperes() -> None:
    outcome, est = _estimate(FaultEvent("f3", "offset", 0.05, 5.0), {"kind": "hold"}, 19.0, 618)
    assert outcome == "isolated" and est.fault == "f3" and est.unit == "mA"
    assert est.value == pytest.approx(50.0, rel=0.2)


@pytest.mark.slow
def test_a_ramp_gives_a_rising_trend() -> None:
    """R_s ramping 5.2 → 13 Ω over 12 s from 5 s: while it ramps the estimate rises."""
    fault = FaultEvent("f1", "set", 13.0, 5.0, "ramp", 12.0)
    _, est = _estimate(fault, {"kind": "constant_speed", "speed": 0.3}, 14.0, 619)
    assert est.fault == "f1"
    assert est.trend_per_min > est.trend_two_sigma > 0


# ---- the estimate live: the session's final isolation ------------------------------------


def _live(
    fault: FaultEvent, profile: dict[str, object], m_pl: float, seed: int, after: float = 5.0
) -> tuple[Isolation, dict[str, Estimate]]:
    """The session's isolation at the end of the run, and every candidate's size (the
    ranking's, the bearing features' for a race defect)."""
    sc = Scenario(
        name=f"{fault.fault}_{seed}",
        duration=fault.onset + after,
        seed=seed,
        profile=profile,
        params={"m_pl": m_pl, "z_init": 11.0},
        faults=[fault],
    )
    session = DiagnosisSession(
        default_dbc(), load_design(), load_calibration(), nominal_model({"m_pl": m_pl})
    )
    replay(session, plant_frames(sc))
    iso = session.diag.isolator
    return iso.current, {**iso.estimates, **iso.feature_estimates}


HOLD: dict[str, object] = {"kind": "hold"}


@pytest.mark.slow
@pytest.mark.parametrize(
    ("fault", "m_pl", "seed"),
    [
        (FaultEvent("f7", "offset", 0.2, 4.0), 33.0, 641),  # the side ball at the edge of contact
        (FaultEvent("f7", "offset", 0.2, 4.0), 16.0, 642),
        (FaultEvent("f13", "offset", 0.2, 4.0), 27.0, 643),
    ],
)
def test_a_probe_bias_at_hold_is_sized_within_20_percent(
    fault: FaultEvent, m_pl: float, seed: int
) -> None:
    """At hold the bearing's group stays a group (no feature window closes: a constant
    unbalance force and a probe bias are one hypothesis at standstill), the probe bias is
    in it and is sized from the secant of the contact forces: the tangent made f7's 20 LSB
    come out 1.41 µm (+600 %) and dropped it from the set. The defect never leads."""
    iso, sizes = _live(fault, HOLD, m_pl, seed)
    bearing = {"f7": ("f6", "f7"), "f13": ("f13", "f15")}[fault.fault]
    assert fault.fault in iso.candidates
    assert iso.leading in bearing
    assert sizes[fault.fault].unit == "µm"
    assert sizes[fault.fault].value == pytest.approx(0.2, rel=0.2)


@pytest.mark.slow
def test_an_unbalance_the_features_isolate_leads_with_its_force() -> None:
    """F_u 100 N at 0.45 m/s down: the features leave f6 alone, and it leads with |F_u|."""
    iso, _ = _live(
        FaultEvent("f6", "set", 100.0, 4.0), {"kind": "constant_speed", "speed": 0.45}, 24.0, 644
    )
    assert iso.candidates == ("f6",) and iso.leading == "f6"
    assert iso.confidence == pytest.approx(1.0)
    assert iso.estimate is not None and iso.estimate.value == pytest.approx(100.0, rel=0.2)


@pytest.mark.slow
def test_a_wire_area_loss_is_sized_in_percent() -> None:
    """A_w −10 % on lower/hoist cycles with 17 kg: the loss within ±20 % of 10 %."""
    iso, sizes = _live(
        FaultEvent("f11", "scale", 0.9, 5.0), {"kind": "lower_hoist"}, 17.0, 645, 7.0
    )
    assert "f11" in iso.candidates
    assert sizes["f11"].unit == "%" and sizes["f11"].value == pytest.approx(10.0, rel=0.2)


@pytest.mark.slow
def test_a_race_defect_is_sized_from_the_ball_pass_feature() -> None:
    """L_d2 0.5 mm at 0.5 m/s up with 21 kg: the features isolate f14 and size the defect
    from the plant-measured relation within ±20 %."""
    iso, sizes = _live(
        FaultEvent("f14", "set", 0.5, 4.0),
        {"kind": "constant_speed", "speed": -0.5},
        21.0,
        646,
        8.0,
    )
    assert "f14" in iso.candidates
    assert sizes["f14"].unit == "mm" and sizes["f14"].value == pytest.approx(0.5, rel=0.2)
    if iso.leading == "f14":
        assert iso.estimate is not None and iso.estimate.quantity == sizes["f14"].quantity


@pytest.mark.slow
def test_a_ramp_that_stops_stays_isolated() -> None:
    """R_s ramping 5.2 → 15.6 Ω over 10 s, then held, at hold with 35 kg: once the evidence
    spans the ramp's end no line θ(t) explains it; the ranking falls back to the evidence
    since the change of course and f1 stays isolated (it fell back to {f1, f4})."""
    fault = FaultEvent("f1", "set", 15.6, 4.0, "ramp", 10.0)
    sc = Scenario(
        name="f1_ramp_stop",
        duration=24.0,
        seed=647,
        profile=HOLD,
        params={"m_pl": 35.0, "z_init": 12.0},
        faults=[fault],
    )
    session = DiagnosisSession(
        default_dbc(), load_design(), load_calibration(), nominal_model({"m_pl": 35.0})
    )
    events = [e for e in replay(session, plant_frames(sc)).events if e.kind == "updated"]
    isolated = [k for k, e in enumerate(events) if e.isolation.candidates == ("f1",)]
    assert isolated, "f1 never isolated"
    assert all(e.isolation.candidates == ("f1",) for e in events[isolated[0] :])
    final = session.diag.isolator.current
    assert final.leading == "f1" and final.estimate is not None
    assert final.estimate.absolute == pytest.approx(15.6, rel=0.2)


# ---- the leader when the bearing features reject candidates (no plant) --------------------
def _est(fault: str, value: float) -> Estimate:
    return Estimate(fault, "q", "u", value, 0.1, 0.0, 0.0)


def test_a_rejected_leader_hands_over_to_the_next_ranked_with_its_size() -> None:
    """The ranking leads f5 < f6 < f7 by AIC; the features reject f5 and f6: f7 leads, with
    its own size and the confidence renormalised over what is left."""
    from pywinch.diagnosis.isolation import FAULT_GROUP, without
    from pywinch.diagnosis.ranking import Ranking

    ranking = Ranking("fault_group", ("f6", "f7", "f5"), {"f6": 0.6, "f7": 0.3, "f5": 0.1}, {})
    base = Isolation(FAULT_GROUP, ("f5", "f6", "f7"), (), "f6", 0.6, _est("f6", 1.0))
    sizes = {"f6": _est("f6", 1.0), "f7": _est("f7", 0.2), "f5": _est("f5", 0.5)}
    out = without(base, {"f6"}, ranking, sizes)
    assert out.candidates == ("f5", "f7") and out.leading == "f7"
    assert out.confidence == pytest.approx(0.75)
    assert out.estimate is not None and out.estimate.value == 0.2
    alone = without(base, {"f6", "f7"}, ranking, sizes)
    assert alone.outcome_name == "isolated" and alone.leading == "f5"
    assert alone.confidence == pytest.approx(1.0) and alone.estimate == sizes["f5"]
    # without the ranking it came from, no leader is named
    assert without(base, {"f6"}).leading is None


def test_a_race_defect_never_leads_a_tie() -> None:
    """Ranked level with the best for want of a window-mean model, a defect comes after
    the modelled candidate of the same AIC."""
    from pywinch.diagnosis.ranking import evidence, rank

    cal = load_calibration()
    table = load_sensitivity()
    rng = np.random.default_rng(5)
    names = ("r20", "r21", "r12")
    n = 40
    t = np.arange(n, dtype=np.float64) * 0.05
    raw = {r: cal.residuals[r].mean + cal.residuals[r].sigma * rng.normal(0, 1, n) for r in names}
    regs = {p: np.ones(n) for p in table.pairs() if p[0] in names}
    ev = evidence(t, raw, regs, cal)
    assert ev is not None
    ranking = rank(ev, table, cal, ("f5", "f7"))
    assert set(ranking.ranked) == {"f5", "f7"} and ranking.leading == "f7"
