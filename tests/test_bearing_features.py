"""Bearing features (pywinch/diagnosis/features.py): the window features on signals of known
content, and on the real plant the split of each bearing's group {defect, unbalance, probe
bias} by the shipped feature calibration, on operating points the calibration never ran."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pywinch.contract import Message
from pywinch.dbc import load_dbc
from pywinch.diagnosis.bulk import assemble_clean
from pywinch.diagnosis.calibration import library_design
from pywinch.diagnosis.design import (
    DiagnosisDesign,
    default_design_path,
    load_calibration,
    load_design,
)
from pywinch.diagnosis.features import (
    BEARINGS,
    FeatureCalibrationError,
    load_feature_calibration,
    window_features,
)
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.pipeline import Diagnoser
from pywinch.diagnosis.session import DiagnosisSession
from pywinch.hil import build_node, node_frame_arrays
from pywinch.plant import FaultEvent, Scenario

N_B = 4
K_CAGE = nominal_model().k_cage


def _theta(n: int, revolutions: float) -> np.ndarray:
    return np.linspace(0.0, 2 * math.pi * revolutions, n)


def test_a_rotating_force_is_the_one_x_feature_only() -> None:
    th = _theta(1000, 7.3)  # not a whole number of revolutions: no leak into the mean
    z = 5.0 * np.exp(1j * (th + 0.7))
    one_x, mean, bp = window_features(z.real, z.imag, th, N_B, K_CAGE)
    assert one_x == pytest.approx(5.0, rel=1e-9)
    assert mean < 1e-9 and bp < 1e-9


def test_a_constant_force_is_the_mean_feature_only() -> None:
    th = _theta(1000, 3.6)
    one_x, mean, bp = window_features(np.full(1000, 2.0), np.full(1000, -1.0), th, N_B, K_CAGE)
    assert mean == pytest.approx(math.hypot(2.0, 1.0), rel=1e-9)
    assert one_x < 1e-9 and bp < 1e-9


def test_impacts_at_the_ball_pass_are_the_ball_pass_feature() -> None:
    th = _theta(4000, 9.0)
    phase = np.mod(N_B * K_CAGE * th, 2 * math.pi)
    impacts = np.where(phase < 0.3, 1.0, 0.0)  # a short pulse every ball pass
    one_x, _mean, bp = window_features(0 * th, impacts, th, N_B, K_CAGE)
    assert bp > 0.02
    assert one_x < 0.01  # the ball-pass order is not the shaft's


def test_the_shipped_calibration_has_every_bearing_and_hypothesis() -> None:
    cal = load_feature_calibration()
    for b in BEARINGS:
        assert set(cal.floors[b.name]) == {"one_x", "mean", "ball_pass"}
        assert all(v > 0 for v in cal.floors[b.name].values())
        assert set(cal.bounds[b.name]) == {"defect", "unbalance", "bias"}


def test_a_broken_calibration_is_a_one_line_error(tmp_path: Path) -> None:
    bad = tmp_path / "f.toml"
    bad.write_text('schema = "pywinch-bearing-features"\nschema_version = 1\n')
    with pytest.raises(FeatureCalibrationError, match=r"f\.toml: no \[bearing1\] table"):
        load_feature_calibration(bad)
    bad.write_text("schema = [")
    with pytest.raises(FeatureCalibrationError, match="not TOML"):
        load_feature_calibration(bad)


# ---- on the real plant ---------------------------------------------------------------------
_PASSIVE = (
    Message.HIL_COMMAND,
    Message.HIL_FAULT_INJECT,
    Message.HIL_PLANT_STATS,
    Message.GW_ALARM,
    Message.GW_STATUS,
    Message.DRIVE_STATUS,
)
ONSET = 1.5


def _run(
    profile: dict[str, object],
    params: dict[str, float],
    seed: int,
    duration: float,
    fault: FaultEvent | None,
) -> Diagnoser:
    db = load_dbc(None)
    sc = Scenario(
        name="t",
        duration=duration,
        seed=seed,
        profile=profile,
        params=params,
        faults=[fault] if fault else [],
    )
    node = build_node(sc)
    fa = node_frame_arrays(node, round(duration / node.tick_s))
    block = assemble_clean(db, fa, {m.frame_id for m in db.messages if m.name in _PASSIVE})
    assert block is not None
    diag = Diagnoser(
        db,
        library_design(),
        load_calibration(),
        nominal_model({"m_pl": params["m_pl"]}),
        feature_calibration=load_feature_calibration(),
    )
    diag.run_block(block)
    return diag


# unseen operating points: speeds, payloads, depths and seeds the calibration tool never uses
CASES = [
    # fault, mode, value (about half of full, or full), profile, payload, depth
    ("f5", "set", 0.4, {"kind": "constant_speed", "speed": 0.45}, 28.0, 6.0),
    ("f6", "set", 60.0, {"kind": "constant_speed", "speed": 0.45}, 28.0, 6.0),
    ("f7", "offset", 0.12, {"kind": "constant_speed", "speed": -0.4}, 12.0, 18.0),
    ("f14", "set", 0.4, {"kind": "constant_speed", "speed": 0.55}, 32.0, 6.0),
    ("f15", "set", 120.0, {"kind": "constant_speed", "speed": -0.4}, 12.0, 18.0),
    ("f13", "offset", 0.12, {"kind": "constant_speed", "speed": 0.55}, 32.0, 6.0),
]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("fault", "mode", "value", "profile", "m_pl", "depth"), CASES, ids=[c[0] for c in CASES]
)
def test_the_features_keep_the_true_fault_and_reject_the_other_two(
    fault: str, mode: str, value: float, profile: dict[str, object], m_pl: float, depth: float
) -> None:
    bearing = next(b for b in BEARINGS if fault in b.faults.values())
    duration = 9.0 if bearing.name == "bearing1" else 12.0
    diag = _run(
        profile,
        {"m_pl": m_pl, "z_init": depth},
        777 + int(fault[1:]),
        duration,
        FaultEvent(fault, mode, value, ONSET),
    )
    verdicts = {v.fault: v for v in diag.features.verdicts(bearing.faults.values(), ONSET)}
    assert not verdicts[fault].rejected, verdicts[fault]
    others = [f for f in bearing.faults.values() if f != fault]
    for other in others:
        assert verdicts[other].rejected, verdicts[other]


@pytest.mark.slow
def test_healthy_and_standstill() -> None:
    # healthy, moving: windows close and nothing about a bearing is claimed by them alone
    diag = _run(
        {"kind": "constant_speed", "speed": 0.35}, {"m_pl": 22.0, "z_init": 7.0}, 4242, 8.0, None
    )
    assert all(len(diag.features.windows[b.name]) > 0 for b in BEARINGS)
    # at standstill no window closes: the group stays a group
    diag = _run(
        {"kind": "hold"},
        {"m_pl": 22.0, "z_init": 7.0},
        4243,
        6.0,
        FaultEvent("f6", "set", 100.0, ONSET),
    )
    assert all(len(diag.features.windows[b.name]) == 0 for b in BEARINGS)
    assert not any(v.rejected for v in diag.features.verdicts(("f5", "f6", "f7"), ONSET))


# ---- through the session: the isolation the alarm carries ----------------------------------
def _design_with_bearing_pairs() -> DiagnosisDesign:
    """The shipped design with both bearings' y residuals (r21, r39) added from the design
    file's library, as issue 12 asks."""
    shipped = load_design()
    data = json.loads(default_design_path().read_text())
    library = {e["name"]: e for e in data["library"]}
    names = list(shipped.residuals)
    signatures = dict(shipped.signatures)
    constraints = dict(shipped.constraints)
    for r in ("r20", "r21", "r38", "r39"):
        if r not in names:
            names.append(r)
            signatures[r] = frozenset(library[r]["faults"])
            constraints[r] = frozenset(library[r]["constraints"])
    return DiagnosisDesign(tuple(names), shipped.faults, signatures, constraints, "test")


def _frames(sc: Scenario) -> list[tuple[float, int, bytes]]:
    node = build_node(sc)
    out = node.run_unpaced(round(sc.duration / node.tick_s), False)
    data = np.ascontiguousarray(out["data"]).astype(np.uint8)
    return [
        (float(t), int(i), bytes(d[:n]))
        for t, i, n, d in zip(out["time"], out["id"], out["len"], data, strict=True)
    ]


@pytest.mark.slow
def test_the_session_names_the_bearing_fault_the_structure_cannot() -> None:
    # an unbalance of bearing 1 at 70 N, lowering at 0.35 m/s with 26 kg from 5 m
    sc = Scenario(
        name="t",
        duration=7.0,
        seed=5151,
        profile={"kind": "constant_speed", "speed": 0.35},
        params={"m_pl": 26.0, "z_init": 5.0},
        faults=[FaultEvent("f6", "set", 70.0, 2.0)],
    )
    frames = _frames(sc)
    design = _design_with_bearing_pairs()
    events_by_chunk = []
    for chunk in (1, 997):  # frame by frame as live, and in large chunks
        session = DiagnosisSession(
            load_dbc(None), design, load_calibration(), nominal_model({"m_pl": 26.0})
        )
        events = []
        for k in range(0, len(frames), chunk):
            for t, fid, d in frames[k : k + chunk]:
                events += session.push(t, fid, d)
            events += session.step()[1]
        events += session.step(flush=True)[1]
        events_by_chunk.append([(e.time, e.kind, e.isolation) for e in events])
    assert events_by_chunk[0] == events_by_chunk[1]
    isolations = [iso for _, kind, iso in events_by_chunk[0] if kind in ("raised", "updated")]
    assert isolations, "not detected"
    assert "f6" in isolations[0].candidates and len(isolations[0].candidates) > 1
    final = isolations[-1]
    assert final.outcome_name == "isolated" and final.candidates == ("f6",)
