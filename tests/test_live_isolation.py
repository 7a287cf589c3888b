"""The live isolation on the real plant: the quantitative ranking wired into the pipeline.

The binary rule named f8 for small encoder biases (f4, f10) and f11 for a depth bias
(f12). Live, the isolation is the ranking's survivors once it has evidence, otherwise every
structurally consistent fault: never a wrong single answer, the true fault always in the
set. Profiles, payloads, depths, seeds and sizes are not the sensitivity table's training
grid (docs/diagnosis.md §5.2)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from pywinch.dbc import default_dbc
from pywinch.diagnosis.alarms import AlarmEvent
from pywinch.diagnosis.design import load_calibration, load_design
from pywinch.diagnosis.isolation import Isolation
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.replay import replay
from pywinch.diagnosis.session import DiagnosisSession, Frame
from pywinch.plant import FaultEvent, Scenario
from tests.diagnosis_support import plant_frames

LSB_THETA_R = 2.3968449810713143e-05  # rad (the DBC's theta_r scale)
LSB_THETA_D = 5.992112452678286e-06  # rad (theta_d)
LSB_Z_PL = 1e-6  # m (z_pl)


def _scenario(
    fault: FaultEvent, profile: dict[str, object], m_pl: float, seed: int, duration: float
) -> Scenario:
    return Scenario(
        name=f"{fault.fault}_{seed}",
        duration=duration,
        seed=seed,
        profile=profile,
        params={"m_pl": m_pl, "z_init": 9.0},
        faults=[fault],
    )


def _session(m_pl: float) -> DiagnosisSession:
    return DiagnosisSession(
        default_dbc(), load_design(), load_calibration(), nominal_model({"m_pl": m_pl})
    )


def _alarms(sc: Scenario) -> list[AlarmEvent]:
    result = replay(_session(float(sc.params["m_pl"])), plant_frames(sc))
    return [e for e in result.events if e.kind in ("raised", "updated")]


MOVING_DOWN = {"kind": "constant_speed", "speed": 0.3}
MOVING_UP = {"kind": "constant_speed", "speed": -0.2}
HOLD = {"kind": "hold"}

# (true fault, fault, profile, payload, seed): biases at a third of 20 LSB and a third of it
SMALL_BIASES = [
    ("f4", FaultEvent("f4", "offset", 20 * LSB_THETA_R / 3, 4.0), MOVING_DOWN, 23.0, 831),
    ("f4", FaultEvent("f4", "offset", 20 * LSB_THETA_R / 3, 4.0), HOLD, 36.0, 832),
    ("f4", FaultEvent("f4", "offset", 20 * LSB_THETA_R / 9, 4.0, "ramp", 3.0), MOVING_UP, 15, 833),
    ("f10", FaultEvent("f10", "offset", 20 * LSB_THETA_D / 3, 4.0), MOVING_UP, 29.0, 834),
    ("f10", FaultEvent("f10", "offset", 20 * LSB_THETA_D / 3, 4.0), HOLD, 13.0, 835),
    ("f10", FaultEvent("f10", "offset", 20 * LSB_THETA_D / 9, 4.0), MOVING_DOWN, 38.0, 836),
    ("f12", FaultEvent("f12", "offset", 20 * LSB_Z_PL, 4.0), HOLD, 21.0, 837),
    ("f12", FaultEvent("f12", "offset", 20 * LSB_Z_PL / 3, 4.0), HOLD, 34.0, 838),
    ("f12", FaultEvent("f12", "offset", 40 * LSB_Z_PL, 4.0, "ramp", 2.0), MOVING_DOWN, 18.0, 839),
]


LOWER_HOIST = {"kind": "lower_hoist"}
# a minute of lower/hoist cycles: the evidence grows to the 30 s ring, the ranking is asked
# about 230 times (at the table's own ratio of 1000 the f10 case ended "isolated f8")
LONG_RUNS = [
    ("f10", FaultEvent("f10", "offset", 20 * LSB_THETA_D / 3, 3.0), LOWER_HOIST, 20.0, 851),
    ("f4", FaultEvent("f4", "offset", 20 * LSB_THETA_R / 3, 3.0), LOWER_HOIST, 30.0, 852),
]


# Encoder biases while the winch holds a load, with 20 s of evidence: a gear-stiffness
# loss (f8) predicts the same offsets of r12 and r30 to within 10 %, and its mesh-force
# regressor follows the gear residuals' slow healthy swing, so before the separation test
# and the measured batch variance (docs/diagnosis.md §5.3, eq. 3-4) the campaign's cases
# ended "isolated f8" (f10 at full and a tenth, f4 ramped to full).
HELD_BIASES = [
    ("f10", FaultEvent("f10", "offset", 20 * LSB_THETA_D, 10.0), HOLD, 35.0, 861),
    ("f10", FaultEvent("f10", "offset", 2 * LSB_THETA_D, 10.0), HOLD, 35.0, 862),
    ("f4", FaultEvent("f4", "offset", 20 * LSB_THETA_R, 6.0, "ramp", 10.0), HOLD, 15.0, 863),
]


@pytest.mark.slow
@pytest.mark.parametrize(("true", "fault", "profile", "m_pl", "seed"), HELD_BIASES)
def test_encoder_biases_at_hold_are_never_named_the_gear(
    true: str, fault: FaultEvent, profile: dict[str, object], m_pl: float, seed: int
) -> None:
    alarms = _alarms(_scenario(fault, profile, m_pl, seed, fault.onset + 20.0))
    assert alarms
    for a in alarms:
        assert a.isolation.outcome_name != "isolated" or a.isolation.candidates == (true,), a
        assert true in a.isolation.candidates, a


@pytest.mark.slow
@pytest.mark.parametrize(("true", "fault", "profile", "m_pl", "seed"), LONG_RUNS)
def test_a_minute_of_cycles_never_ends_in_a_wrong_single_answer(
    true: str, fault: FaultEvent, profile: dict[str, object], m_pl: float, seed: int
) -> None:
    alarms = _alarms(_scenario(fault, profile, m_pl, seed, 60.0))
    assert alarms
    for a in alarms:
        assert a.isolation.outcome_name != "isolated" or a.isolation.candidates == (true,), a
        assert true in a.isolation.candidates, a


@pytest.mark.parametrize(("true", "fault", "profile", "m_pl", "seed"), SMALL_BIASES)
def test_small_biases_are_never_a_wrong_single_answer_live(
    true: str, fault: FaultEvent, profile: dict[str, object], m_pl: float, seed: int
) -> None:
    alarms = _alarms(_scenario(fault, profile, m_pl, seed, fault.onset + 5.0))
    for a in alarms:  # every alarm the technician sees, not only the last
        assert a.isolation.outcome_name != "isolated" or a.isolation.candidates == (true,), a
        assert true in a.isolation.candidates, a
    assert alarms[1:] == [a for a in alarms if a.kind == "updated"]  # raised once


def test_stator_resistance_on_a_moving_profile_ends_isolated() -> None:
    """f1 (R_s 5.2 → 15.6 Ω) lowering 24 kg: a group at the first alarm, f1 once ranked."""
    alarms = _alarms(_scenario(FaultEvent("f1", "set", 15.6, 4.0), MOVING_DOWN, 24.0, 841, 10.0))
    assert alarms and all("f1" in a.isolation.candidates for a in alarms)
    final = alarms[-1].isolation
    assert final.outcome_name == "isolated" and final.candidates == ("f1",)


def test_current_bias_ends_isolated() -> None:
    """f3 (+50 mA on i_a) hoisting 31 kg."""
    alarms = _alarms(_scenario(FaultEvent("f3", "offset", 0.05, 4.0), MOVING_UP, 31.0, 842, 8.0))
    assert alarms and all("f3" in a.isolation.candidates for a in alarms)
    final = alarms[-1].isolation
    assert final.outcome_name == "isolated" and final.candidates == ("f3",)


Timeline = list[tuple[float, str, Isolation]]


def _events_in_chunks(frames: list[Frame], chunk: int, m_pl: float) -> Timeline:
    session = _session(m_pl)
    events: list[AlarmEvent] = []
    for k in range(0, len(frames), chunk):
        for t, fid, d in frames[k : k + chunk]:
            events += session.push(t, fid, d)
        events += session.step()[1]
    events += session.step(flush=True)[1]
    return [(e.time, e.kind, e.isolation) for e in events]


def test_live_and_chunked_give_the_same_ranked_events() -> None:
    """Frame by frame as live, in odd chunks, and the offline replay: the same events
    (the ranking's batch boundaries are window indices, its evidence windows up to a time)."""
    sc = _scenario(
        FaultEvent("f10", "offset", 20 * LSB_THETA_D / 3, 3.0), MOVING_UP, 27.0, 843, 6.0
    )
    frames = plant_frames(sc)
    live = _events_in_chunks(frames, 1, 27.0)
    assert live == _events_in_chunks(frames, 997, 27.0)
    offline = replay(_session(27.0), frames)
    assert live == [(e.time, e.kind, e.isolation) for e in offline.events]
    ranked = [iso for _, kind, iso in live if kind == "updated"]
    assert ranked, "the ranking never updated the isolation"


def test_replay_json_carries_the_leader_its_confidence_and_size(tmp_path: Path) -> None:
    """``pywinch replay --json`` as a user runs it: the alarm records and the summary
    name the leading candidate, its confidence and its size in its own unit."""
    log = tmp_path / "bias.log"
    run = [sys.executable, "-m", "pywinch"]
    sim = subprocess.run(
        [*run, "simulate", "current_sensor_bias", "-o", str(log), "--duration", "20"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert sim.returncode == 0, sim.stderr
    done = subprocess.run(
        [*run, "replay", str(log), "--json"], capture_output=True, text=True, check=False
    )
    records = [json.loads(line) for line in done.stdout.splitlines()]
    alarms = [r for r in records if r["type"] == "alarm"]
    assert all({"leading", "confidence", "estimate"} <= set(r) for r in alarms)
    ranked = [r for r in alarms if r["leading"] is not None]
    assert ranked and ranked[0]["event"] == "updated" and ranked[0]["leading"] == "f3"
    summary = records[-1]
    assert summary["type"] == "summary" and summary["leading"] == "f3"
    assert 0.0 < summary["confidence"] <= 1.0
    est = summary["estimate"]
    assert est["unit"] == "mA" and est["sigma2"] > 0 and "trend" in est
    injected = next(r for r in records if r["type"] == "injection")
    assert est["value"] == pytest.approx(1000 * float(injected["fi_value"]), rel=0.2)
