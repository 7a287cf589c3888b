"""Fault size estimation on the real plant (profiles, payloads and seeds not in the table's
training grid): θ̂ ± 2σ in the fault's own unit, and the trend of a ramp."""

from __future__ import annotations

import pytest

from pywinch.diagnosis.estimation import Estimate, estimate
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.sensitivity import load_sensitivity
from pywinch.plant import FaultEvent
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
