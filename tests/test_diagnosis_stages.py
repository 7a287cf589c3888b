"""The diagnosis stages one at a time, on real plant frames: assembly (and its stream
objects), decode, residuals, detection, isolation, alarms, and the status snapshot."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from pywinch.dbc import SENSOR_MESSAGES, default_dbc
from pywinch.diagnosis.alarms import AlarmManager
from pywinch.diagnosis.assembly import (
    DRIVE_GROUP,
    FILLED,
    FRESH,
    HELD,
    LOST,
    SAME_RATE,
    Block,
    SampleAssembler,
    SensorEvent,
    StreamStatus,
    block_slice,
    measurement_streams,
)
from pywinch.diagnosis.decoder import MeasurementDecoder, MessageDecoder
from pywinch.diagnosis.design import load_calibration, load_design
from pywinch.diagnosis.detection import DetectionEvent, DetectionStage
from pywinch.diagnosis.isolation import (
    FAULT_GROUP,
    ISOLATED,
    IsolationStage,
    structural_isolation,
)
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.pipeline import DiagnosisStatus
from pywinch.diagnosis.residuals import GENERATORS, ResidualBlock, ResidualStage
from pywinch.diagnosis.session import Frame
from pywinch.plant import FaultEvent, Scenario
from tests.diagnosis_support import drop_ids, healthy_frames, plant_frames, run

DB = default_dbc()
DESIGN = load_design()
CAL = load_calibration()
STREAMS = measurement_streams(DB)
AVAILABLE = set(STREAMS)


def _first(seconds: float) -> list[Frame]:
    return [f for f in healthy_frames() if f[0] < seconds]


def _assemble(frames: list[Frame]) -> tuple[SampleAssembler, Block]:
    asm = SampleAssembler(DB)
    for t, fid, data in frames:
        asm.push(t, fid, data)
    block = asm.pop(flush=True)
    assert block is not None
    return asm, block


def _decode(block: Block) -> dict[str, np.ndarray]:
    return MeasurementDecoder(DB, (*DRIVE_GROUP, *SAME_RATE), AVAILABLE).decode(block)


def _residual_stage() -> ResidualStage:
    return ResidualStage(DESIGN.residuals, nominal_model(), 0.001, STREAMS)


def _parts(block: Block) -> list[Block]:
    """The block split where a stream is lost or back (as the pipeline splits it)."""
    lost = np.zeros(len(block), dtype=np.int64)
    for bit, stream in enumerate(sorted(block.quality)):
        lost |= (block.quality[stream] == LOST).astype(np.int64) << bit
    cuts = [0, *(np.flatnonzero(np.diff(lost)) + 1).tolist(), len(block)]
    return [block_slice(block, a, b) for a, b in itertools.pairwise(cuts)]


def _residuals(frames: list[Frame]) -> list[ResidualBlock]:
    _, block = _assemble(frames)
    stage, status = _residual_stage(), StreamStatus()
    return [stage.run(p, _decode(p), status.update(p)) for p in _parts(block)]


def _f1_scenario() -> Scenario:
    sc = Scenario(name="f1", duration=4.0, seed=5, profile={"kind": "lower_hoist"})
    sc.faults.append(FaultEvent("f1", "set", 15.6, 2.0))  # stator resistance x3: r9
    return sc


# ---- assembly ------------------------------------------------------------------------------
def test_assembly_gives_one_sample_per_drive_tick_and_bridges_a_lost_frame() -> None:
    frames = _first(2.0)
    drum = DB.get_message_by_name("DrumEncoder_Position")
    asm, clean = _assemble(frames)
    ticks = sum(1 for f in frames if f[1] == DB.get_message_by_name(DRIVE_GROUP[0]).frame_id)
    assert len(clean) == asm.stats.samples == ticks
    for name in (*DRIVE_GROUP, *SAME_RATE):
        assert set(clean.quality[name].tolist()) == {FRESH}, name
    assert set(clean.quality["Depth_Payload"].tolist()) <= {FRESH, HELD}
    # one drum-encoder frame lost: its sample is FILLED, bridged between its neighbours
    k = 1000
    drum_frames = [i for i, f in enumerate(frames) if f[1] == drum.frame_id]
    lossy = frames[: drum_frames[k]] + frames[drum_frames[k] + 1 :]
    asm2, block = _assemble(lossy)
    assert asm2.stats.lost == asm2.stats.lost_by_message[drum.name] == 1
    quality = block.quality[drum.name]
    assert quality[k] == FILLED and (np.delete(quality, k) == FRESH).all()
    theta = MessageDecoder(drum).decode(block.payloads[drum.name], ["theta_d"])["theta_d"]
    assert min(theta[k - 1], theta[k + 1]) <= theta[k] <= max(theta[k - 1], theta[k + 1])


def test_a_stream_object_after_an_outage_meets_its_own_ticks() -> None:
    frames = _first(2.0)
    name = "Bearing1_Displacement"
    bearing = DB.get_message_by_name(name)
    _, reference = _assemble(frames)
    asm, block = _assemble(drop_ids(frames, bearing.frame_id, 0.5, 0.7))
    stream = asm.streams[name]
    quality = block.quality[name]
    lost = np.flatnonzero(quality == LOST)
    # the samples of the outage LOST (not waited for), no other
    assert len(lost) == 200 and (block.time[lost] >= 0.5).all() and (block.time[lost] < 0.7).all()
    after = np.arange(len(block)) > lost[-1]
    assert (quality[after] == FRESH).all()
    # back on its own ticks: the same payloads as in the run without the outage
    assert (block.payloads[name][after] == reference.payloads[name][after]).all()
    assert asm.lost_streams() == []
    assert asm.stats.lost_by_message[name] == 0  # an outage, not frames lost by counter
    assert not stream.silent(asm.now, asm.first_time)


# ---- decode --------------------------------------------------------------------------------
def test_the_decode_stage_gives_the_cantools_values_of_each_sample() -> None:
    frames = _first(0.5)
    _, block = _assemble(frames)
    meas = _decode(block)
    assert set(meas) == AVAILABLE
    currents = DB.get_message_by_name("Drive_Currents")
    ref = [currents.decode(d) for _, fid, d in frames if fid == currents.frame_id]
    assert meas["i_a"].tolist() == [r["i_a"] for r in ref if isinstance(r, dict)]
    assert np.array_equal(meas["z_pl"], block.slow["z_pl"])
    probe = MeasurementDecoder(DB, DRIVE_GROUP, {"i_a", "i_b"}, {"i_a": 0.5})
    shifted = probe.decode(block)
    assert set(shifted) == {"i_a", "i_b"}
    assert np.array_equal(shifted["i_a"], meas["i_a"] + 0.5)


# ---- residuals -----------------------------------------------------------------------------
def test_the_residual_stage_gives_the_same_residuals_in_any_split() -> None:
    _, block = _assemble(_first(1.0))
    whole = _residual_stage().run(block, _decode(block), StreamStatus().update(block))
    stage, status = _residual_stage(), StreamStatus()
    pieces = [block_slice(block, a, a + 37) for a in range(0, len(block), 37)]
    split = [stage.run(p, _decode(p), status.update(p)) for p in pieces]
    assert set(whole.values) == set(DESIGN.residuals)
    for r in DESIGN.residuals:
        assert np.array_equal(whole.values[r], np.concatenate([s.values[r] for s in split]))
        assert not whole.bad[r].any()
    assert whole.suspended == whole.restarted == whole.resumed == frozenset()


def test_the_residual_stage_suspends_what_a_lost_stream_feeds_and_restarts_it() -> None:
    bearing = DB.get_message_by_name("Bearing2_Displacement")
    blocks = _residuals(drop_ids(_first(2.0), bearing.frame_id, 0.5, 1.0))
    needing = {r for r in DESIGN.residuals if "x_inn2" in GENERATORS[r].measurements}
    assert needing == {"r38", "r39"}
    suspended = [b for b in blocks if b.suspended]
    assert len(suspended) == 1 and suspended[0].suspended == needing
    assert np.isnan(suspended[0].values["r38"]).all() and suspended[0].bad["r38"].all()
    assert not np.isnan(suspended[0].values["r9"]).any()
    back = blocks[blocks.index(suspended[0]) + 1]
    assert back.resumed == back.restarted == needing
    assert not back.suspended and not np.isnan(back.values["r38"]).any()


# ---- detection -----------------------------------------------------------------------------
def _detect(blocks: list[ResidualBlock]) -> tuple[DetectionStage, list[DetectionEvent]]:
    stage = _residual_stage()
    settling = {r: stage.settling_time(r) for r in DESIGN.residuals}
    det = DetectionStage(CAL, DESIGN.residuals, settling, 0.001)
    events: list[DetectionEvent] = []
    for b in blocks:
        events += det.push(b)[1]
    return det, events


def test_detection_fires_on_a_shift_of_the_real_residual_and_not_without() -> None:
    blocks = _residuals(_first(6.0))
    _, healthy = _detect(blocks)
    assert healthy == []
    cal = CAL.residuals["r9"]
    shift = cal.deadband + 5.0 * cal.sigma  # five σ beyond the quantisation deadband
    shifted = [
        dataclasses.replace(b, values={**b.values, "r9": b.values["r9"] + shift * (b.time >= 4.0)})
        for b in blocks
    ]
    det, events = _detect(shifted)
    assert [(e.residual, e.fired) for e in events] == [("r9", frozenset({"r9"}))]
    # z ≈ 5 a window, the CUSUM gains δ(z − δ/2) ≈ 4.5 a window: over h = 14.5 in the 4th
    assert 4.0 < events[0].time <= 4.0 + 4 * CAL.window * 0.001 + 1e-9
    assert events[0].cusum > CAL.residuals["r9"].threshold
    assert det.above() == {"r9"} and det.fired == {"r9"}
    det.acknowledge()
    assert det.fired == set() and det.above() == set()


def _cut(rb: ResidualBlock, a: int, b: int, restarted: frozenset[str]) -> ResidualBlock:
    values = {r: v[a:b] for r, v in rb.values.items()}
    bad = {r: v[a:b] for r, v in rb.bad.items()}
    return ResidualBlock(rb.time[a:b], values, bad, frozenset(), restarted=restarted)


def test_detection_waits_out_the_warm_up_of_a_restarted_residual() -> None:
    (rb,) = _residuals(_first(3.0))
    half = len(rb) // 2
    det, _ = _detect([_cut(rb, 0, half, frozenset())])
    assert det.warming_up() == frozenset()
    windows, _ = det.push(_cut(rb, half, len(rb), frozenset({"r33"})))
    n = det.warmup_windows("r33")
    assert n == int(np.ceil(20 * GENERATORS["r33"].tau / (CAL.window * 0.001))) + 1
    assert len(windows) > n
    assert ["r33" in w.features for w in windows] == [False] * n + [True] * (len(windows) - n)
    assert all("r9" in w.features for w in windows)  # the others go on deciding


# ---- isolation -----------------------------------------------------------------------------
def test_isolation_of_detection_events_as_the_pipeline_alarms_them() -> None:
    result = run(plant_frames(_f1_scenario()))
    diag = result.session.diag
    assert diag.detections
    alarms = [e for e in result.events if e.kind in ("raised", "updated")]
    # every isolation event is alarmed, at its time: the detections' and the ranking's
    assert [e.isolation for e in diag.isolations] == [a.isolation for a in alarms]
    assert [e.time for e in diag.isolations] == [a.time for a in alarms]
    # a stage with the pipeline's ranking gives the detections' isolations again
    stage = IsolationStage(DESIGN.signatures, DESIGN.faults, diag.isolator.ranker)
    events = stage.update(diag.detections)
    at_detections = [e for e in diag.isolations if e.detection is not None]
    assert [e.isolation for e in events] == [e.isolation for e in at_detections]
    assert all(e.detection is d for e, d in zip(events, diag.detections, strict=True))
    assert diag.isolation().outcome == ISOLATED and diag.isolation().candidates == ("f1",)
    # a fired set no single fault explains
    two = DetectionEvent(9.0, "r7", 20.0, frozenset({"r7", "r38"}))
    (ev,) = stage.update([two])
    assert ev.isolation == structural_isolation({"r7", "r38"}, DESIGN.signatures, DESIGN.faults)
    assert ev.isolation.outcome_name == "unexplained"
    stage.acknowledge()
    assert stage.current.outcome_name == "no_fault"


# ---- alarms --------------------------------------------------------------------------------
def _decoded(name: str, data: bytes) -> dict[str, object]:
    values = DB.get_message_by_name(name).decode(data, decode_choices=False)
    assert isinstance(values, dict)
    return dict(values)


def test_alarms_from_isolation_and_sensor_events_as_dbc_frames() -> None:
    r9 = DESIGN.residuals.index("r9")
    r38 = DESIGN.residuals.index("r38")
    snapshot = DiagnosisStatus(
        frames=1000, frames_lost=3, frames_invalid=2, lost_streams=("Bearing2_Displacement",),
        residuals=DESIGN.residuals, suspended=frozenset({"r38"}), fired=frozenset({"r9"}),
        above=frozenset({"r9"}),
    )  # fmt: skip
    alarms = AlarmManager(DB, DESIGN, DESIGN.residuals, lambda: snapshot)
    stage = IsolationStage(DESIGN.signatures, DESIGN.faults)
    (iso,) = stage.update([DetectionEvent(5.0, "r9", 15.0, frozenset({"r9"}))])
    events = alarms.update(5.0, [iso], [SensorEvent(4.0, "Bearing2_Displacement", True)])
    assert [(e.kind, e.residuals, e.sensors) for e in events] == [
        ("raised", ("r9",), ()),
        ("sensor_lost", (), ("Bearing2_Displacement",)),
    ]
    frames = {f.name: f for f in alarms.due(5.0)}
    status = _decoded("GW_Status", frames["GW_Status"].data)
    assert status["gw_state"] == 2  # degraded
    assert status["gw_sensors_lost"] == 1 << SENSOR_MESSAGES.index("Bearing2_Displacement")
    assert status["gw_residuals_suspended"] == 1 << r38
    assert (status["gw_frames_lost"], status["gw_frames_invalid"]) == (3, 2)
    alarm = _decoded("GW_Alarm", frames["GW_Alarm"].data)
    assert alarm["alarm_latched"] == 1 and alarm["alarm_acknowledged"] == 0
    # r9 alone: f1 and f4 both explain it (the binary rule named f1 for its complete
    # signature; a rotor-angle bias whose other residuals are slower is not excluded)
    assert alarm["alarm_isolation"] == FAULT_GROUP and alarm["alarm_severity"] == 2
    assert alarm["alarm_candidates"] == iso.isolation.mask(DESIGN.faults) == 1 << 0 | 1 << 3
    assert alarm["alarm_residuals_fired"] == alarm["alarm_cusum_exceeded"] == 1 << r9
    # an acknowledge: one frame shows it at once, then the alarm is no longer latched
    ack = DB.get_message_by_name("GW_Ack").encode({"ack_mask": 0, "ack_counter": 7})
    event = alarms.handle_ack(5.5, ack)
    assert event is not None and event.kind == "acknowledged" and event.residuals == ("r9",)
    shown = _decoded("GW_Alarm", alarms.due(5.5)[0].data)
    assert shown["alarm_acknowledged"] == 1 and shown["alarm_latched"] == 0
    assert alarms.handle_ack(5.6, ack) is None and alarms.acks_ignored == 1  # a duplicate


# ---- the composed pipeline and its snapshot ------------------------------------------------
def test_the_status_snapshot_of_a_session_with_a_silent_node() -> None:
    bearing = DB.get_message_by_name("Bearing2_Displacement")
    frames = drop_ids(_first(3.0), bearing.frame_id, 2.0, 3.0)
    result = run(frames)
    session = result.session
    status = session.status()
    assert status.frames == len(frames) and status.samples == result.samples
    assert status.lost_streams == ("Bearing2_Displacement",)
    assert status.suspended == {"r38", "r39"}
    assert status.residual_state("r38") == "suspended"
    assert status.residual_state("r9") == "running"
    assert status.residual_state("r8") == "n/a"  # not in the shipped design
    assert status.residuals == DESIGN.residuals and status.unavailable == ()
    assert set(status.cusum) == set(status.thresholds) == set(DESIGN.residuals)
    assert status.thresholds["r9"] == CAL.residuals["r9"].threshold
    assert status.isolation.outcome_name == "no_fault" and status.fired == frozenset()
    assert status.start == frames[0][0] and status.time == frames[-1][0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        status.fired = frozenset({"r9"})  # type: ignore[misc]
    # the events were handed to the alarm stage: nothing left to take
    assert session.diag.take_events() == ([], [])
    assert [e.kind for e in session.alarms.events] == ["sensor_lost"]
