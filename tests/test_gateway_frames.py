"""GW_Diagnosis and GW_Integrity (pywinch/diagnosis/gateway_frames.py, docs/bus.md) on the real
plant's frames: offline frame by frame, in chunks as replay runs them, and live on python-can's
virtual bus with the plant in the loop.

- f1 (R_s 5.2 → 15.6 Ω) and f3 (+50 mA on i_a): the frames name the leader, its confidence and
  its size in the fault's own unit (Ω, A), the same as the timeline's estimate;
- a whole-bus gap: GW_Integrity says ``bus_gap`` for the whole bus, counts the gap and the
  samples that fell into it, and is no longer active once the diagnosis has recovered;
- live and in chunks: the same frames on change, the same final content."""

from __future__ import annotations

import dataclasses
import threading
from typing import Any

import can
import pytest

from pywinch.dbc import default_dbc
from pywinch.diagnosis.alarms import AlarmEvent
from pywinch.diagnosis.design import load_calibration, load_design
from pywinch.diagnosis.gateway_frames import OutFrame
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.session import DiagnosisSession, Frame
from pywinch.plant import FaultEvent, Scenario
from tests.bus_faults_support import gap, healthy
from tests.diagnosis_support import plant_frames, session

DB = default_dbc()
DIAGNOSIS = DB.get_message_by_name("GW_Diagnosis")
INTEGRITY = DB.get_message_by_name("GW_Integrity")
HOIST = {"kind": "constant_speed", "speed": -0.2}
LOWER = {"kind": "constant_speed", "speed": 0.3}

Sent = list[tuple[float, dict[str, Any]]]


def _session(m_pl: float = 20.0) -> DiagnosisSession:
    return DiagnosisSession(DB, load_design(), load_calibration(), nominal_model({"m_pl": m_pl}))


def _scenario(fault: FaultEvent, profile: dict[str, object], m_pl: float, seed: int,
              duration: float) -> Scenario:  # fmt: skip
    return Scenario(name=f"{fault.fault}_{seed}", duration=duration, seed=seed, profile=profile,
                    params={"m_pl": m_pl, "z_init": 9.0}, faults=[fault])  # fmt: skip


def _decode(frame: OutFrame) -> dict[str, Any]:
    msg = DIAGNOSIS if frame.frame_id == DIAGNOSIS.frame_id else INTEGRITY
    out = msg.decode(frame.data, decode_choices=True)
    assert isinstance(out, dict)
    return {k: v if isinstance(v, int | float) else str(v) for k, v in out.items()}


def _live_like(session: DiagnosisSession, frames: list[Frame], chunk: int = 1
               ) -> tuple[list[AlarmEvent], list[tuple[float, OutFrame]]]:  # fmt: skip
    """Frames pushed, run and the gateway frames taken every ``chunk`` frames (1: as the
    live loop does, after every frame)."""
    events: list[AlarmEvent] = []
    sent: list[tuple[float, OutFrame]] = []
    for k, (t, fid, data) in enumerate(frames, 1):
        events += session.push(t, fid, data)
        if k % chunk == 0:
            events += session.step()[1]
            sent += [(session.now, f) for f in session.due()]
    events += session.step(flush=True)[1]
    sent += [(session.now, f) for f in session.due()]
    return events, sent


def _named(sent: list[tuple[float, OutFrame]], name: str) -> Sent:
    return [(t, _decode(f)) for t, f in sent if f.name == name]


def _last_ranked(events: list[AlarmEvent]) -> AlarmEvent:
    return next(e for e in reversed(events) if e.isolation.estimate is not None)


# ---- the size in the fault's own unit --------------------------------------------------------
@pytest.mark.parametrize(
    ("fault", "profile", "m_pl", "seed", "signal", "injected"),
    [
        (FaultEvent("f1", "set", 15.6, 4.0), LOWER, 24.0, 841, "diag_f1_value", 15.6 - 5.2),
        (FaultEvent("f3", "offset", 0.05, 4.0), HOIST, 31.0, 842, "diag_f3_value", 0.05),
    ],
)
def test_the_diagnosis_frame_carries_the_leader_and_its_size(
    fault: FaultEvent, profile: dict[str, object], m_pl: float, seed: int, signal: str,
    injected: float,
) -> None:  # fmt: skip
    """f1: ΔR_s in Ω (R_s = 5.2 Ω + ΔR_s); f3: the bias in A (the timeline says mA)."""
    frames = plant_frames(_scenario(fault, profile, m_pl, seed, fault.onset + 6.0))
    events, sent = _live_like(_session(m_pl), frames)
    diagnosis = _named(sent, "GW_Diagnosis")
    assert diagnosis, "no GW_Diagnosis sent"
    assert min(t for t, _ in diagnosis) >= fault.onset  # only while an alarm is latched
    latched = [d for _, d in diagnosis if d["diag_latched"] == 1]
    assert len(latched) >= 30  # 100 ms while latched, over the seconds after the alarm
    final = latched[-1]
    assert final["diag_fault"] == fault.fault
    assert final["diag_isolation"] == "isolated"
    assert 0.0 < final["diag_confidence"] <= 1.0
    assert final["diag_estimated"] == 1
    assert final[signal] == pytest.approx(injected, rel=0.2)
    assert final[signal.replace("value", "sigma2")] > 0
    # the frame says what the timeline and the JSON records say, in the fault's own unit
    est = _last_ranked(events).isolation.estimate
    assert est is not None and est.fault == fault.fault
    lsb = DIAGNOSIS.get_signal_by_name(signal).scale
    ranked = [d for _, d in diagnosis if d["diag_fault"] == fault.fault]
    assert min(abs(d[signal] - est.theta) for d in ranked) <= lsb
    # before a leader is named the page is 0 and carries no estimate
    unnamed = [d for _, d in diagnosis if d["diag_fault"] == "none"]
    assert all(d["diag_estimated"] == 0 for d in unnamed)


def test_an_acknowledge_sends_one_unlatched_diagnosis_and_then_none() -> None:
    """The current-sensor bias: acknowledged, the frame shows it once with diag_latched = 0;
    the bias persists and a new alarm sends the diagnosis again."""
    frames = plant_frames("current_sensor_bias", 20.0)
    ack = DB.get_message_by_name("GW_Ack")
    s = session()
    sent: list[tuple[float, OutFrame]] = []
    acked = False
    for t, fid, data in frames:
        s.push(t, fid, data)
        s.step()
        if not acked and t >= 18.0:
            s.push(t, ack.frame_id, ack.encode({"ack_mask": 0, "ack_counter": 1}))
            acked = True
        sent += [(t, f) for f in s.due(t)]
    diagnosis = _named(sent, "GW_Diagnosis")
    unlatched = [(t, d) for t, d in diagnosis if d["diag_latched"] == 0]
    assert len(unlatched) == 1 and unlatched[0][0] >= 18.0
    before = [d for t, d in diagnosis if t < unlatched[0][0]]
    assert before and before[-1]["diag_latched"] == 1


# ---- the integrity report --------------------------------------------------------------------
def test_a_bus_gap_is_reported_with_its_samples_lost() -> None:
    """Every node silent 50 ms at 3 s: bus_gap, the whole bus, one gap, about 50 drive ticks
    lost; active while the diagnosis warms up again, then past; no alarm, no diagnosis."""
    frames = gap(list(healthy(8.0)), 3.0, 0.05)
    _, sent = _live_like(_session(), frames)
    integrity = _named(sent, "GW_Integrity")
    assert {d["integ_page"] for _, d in integrity} == {0, 1, 2}
    before = [d for t, d in integrity if t < 3.0]
    assert before and all(d["integ_condition"] == "none" for d in before)
    after = [(t, d) for t, d in integrity if t >= 3.05]
    assert after[0][1]["integ_condition"] == "bus_gap" and after[0][1]["integ_active"] == 1
    assert all(d["integ_condition"] == "bus_gap" and d["integ_streams"] == 0 for _, d in after)
    page0 = [d for _, d in after if d["integ_page"] == 0]
    assert page0 and all(d["integ_gaps"] == 1 for d in page0)
    assert 45 <= page0[-1]["integ_samples_lost"] <= 55
    page1 = [d for _, d in after if d["integ_page"] == 1]
    assert page1[-1]["integ_segments"] == 2 and page1[-1]["integ_duplicates"] == 0
    assert after[-1][1]["integ_active"] == 0  # recovered before the end of the log
    assert not _named(sent, "GW_Diagnosis")
    status = [_decode_status(f) for _, f in sent if f.name == "GW_Status"]
    assert "degraded" in status and status[-1] == "running"


def _decode_status(frame: OutFrame) -> str:
    out = DB.get_message_by_name("GW_Status").decode(frame.data, decode_choices=True)
    assert isinstance(out, dict)
    return str(out["gw_state"])


def test_a_lost_sensor_is_the_latest_condition_with_its_stream() -> None:
    """The depth sensor silent 1 s: sensor_lost, its bit of the gw_sensors_lost order."""
    depth = DB.get_message_by_name("Depth_Payload").frame_id
    frames = [f for f in healthy(8.0) if not (f[1] == depth and 3.0 <= f[0] < 4.0)]
    _, sent = _live_like(_session(), frames)
    lost = [d for t, d in _named(sent, "GW_Integrity") if d["integ_condition"] == "sensor_lost"]
    assert lost
    from pywinch.contract import SENSOR_MESSAGES

    assert all(d["integ_streams"] == 1 << SENSOR_MESSAGES.index("Depth_Payload") for d in lost)
    page2 = [d for d in lost if d["integ_page"] == 2]
    assert page2 and page2[-1]["integ_sensors_lost"] == 1


# ---- the same frames live and in chunks ------------------------------------------------------
def _changes(sent: Sent) -> list[tuple[Any, ...]]:
    """The GW_Diagnosis frames that changed the leader, the isolation state or the latch."""
    out: list[tuple[Any, ...]] = []
    for t, d in sent:
        key = (d["diag_fault"], d["diag_isolation"], d["diag_latched"])
        if not out or out[-1][1:] != key:
            out.append((t, *key))
    return out


def test_live_and_chunked_send_the_same_diagnosis_and_integrity() -> None:
    """A disturbed f3 log (a gap, a replayed block) frame by frame as live and in chunks of
    997 frames as replay: the same changes of GW_Diagnosis at the same plant times, and the
    same content of both frames at the end."""
    from tests.bus_faults_support import fault_frames, repeat_block

    frames = list(fault_frames("f3"))
    frames = gap(frames, 3.0, 0.05)
    frames = repeat_block(frames, 5.0, 0.2, 2)
    live_session, chunked_session = _session(), _session()
    _, live = _live_like(live_session, frames)
    _, chunked = _live_like(chunked_session, frames, chunk=997)
    live_changes = _changes(_named(live, "GW_Diagnosis"))
    assert live_changes and live_changes[-1][1] == "f3"
    # chunked, a change is seen at the end of its chunk: the same changes, in the same order
    assert [c[1:] for c in _changes(_named(chunked, "GW_Diagnosis"))] == [
        c[1:] for c in live_changes
    ]
    counter = {"diag_counter"}
    for a in (live_session, chunked_session):
        assert a.alarms.latched
    ends = [
        {k: v for k, v in _decode(s.alarms.diagnosis_frame()).items() if k not in counter}
        for s in (live_session, chunked_session)
    ]
    assert ends[0] == ends[1]
    for page in range(3):  # every page (each session is at its own page in turn)
        values = [
            s.alarms.integrity.values(s.status(), s.alarms.degraded(s.status()), page)
            for s in (live_session, chunked_session)
        ]
        assert values[0] == values[1]
    condition = INTEGRITY.get_signal_by_name("integ_condition").choices
    assert condition is not None
    assert str(condition[int(values[0]["integ_condition"])]) == "duplicates"  # the latest
    assert values[0]["integ_counter_jumps"] == 0


# ---- live, on python-can's virtual bus, the plant in the loop --------------------------------
def test_live_on_the_virtual_bus_the_gateway_sends_the_bias_in_ampere() -> None:
    """``pywinch plant`` (the C++ core, hosted) and the live service on one virtual bus in
    real time, a third node listening: GW_Diagnosis names f3 with its bias in A, GW_Integrity
    goes out every cycle, and the service's frames are the ones the bus carried."""
    from pywinch.bus import open_bus
    from pywinch.diagnosis.live import run_live
    from pywinch.hil import HostOptions, build_node, serve

    channel = "pywinch-test-gwframes"
    fault = FaultEvent("f3", "offset", 0.05, 3.0)
    sc = _scenario(fault, HOIST, 31.0, 842, 9.0)
    sc = dataclasses.replace(sc, name="gwframes_live")
    diag_bus = open_bus("virtual", channel, receive_own_messages=False)
    listener = open_bus("virtual", channel, receive_own_messages=False)
    live = _session(31.0)
    done = threading.Event()
    heard: list[can.Message] = []

    def plant() -> None:
        bus = open_bus("virtual", channel)
        try:
            serve(bus, build_node(sc), HostOptions(time_scale=1.0, duration=sc.duration))
        finally:
            bus.shutdown()
            done.set()

    def listen() -> None:
        while not done.is_set():
            msg = listener.recv(0.05)
            if msg is not None and msg.arbitration_id in (DIAGNOSIS.frame_id, INTEGRITY.frame_id):
                heard.append(msg)

    threads = [threading.Thread(target=plant), threading.Thread(target=listen)]
    for th in threads:
        th.start()
    try:
        run_live(live, diag_bus, listen_only=False, should_stop=done.is_set)
    finally:
        for th in threads:
            th.join()
        diag_bus.shutdown()
        listener.shutdown()
    diagnosis = [
        _decode(OutFrame(m.arbitration_id, bytes(m.data), "GW_Diagnosis"))
        for m in heard
        if m.arbitration_id == DIAGNOSIS.frame_id
    ]
    integrity = [m for m in heard if m.arbitration_id == INTEGRITY.frame_id]
    assert len(integrity) >= 30  # every 100 ms over the run
    assert live.sent_count["GW_Integrity"] >= len(integrity)
    named = [d for d in diagnosis if d["diag_fault"] == "f3" and d["diag_estimated"] == 1]
    assert named, f"no GW_Diagnosis naming f3 among {len(diagnosis)}"
    assert named[-1]["diag_f3_value"] == pytest.approx(0.05, rel=0.2)
    assert named[-1]["diag_f3_sigma2"] > 0


def test_a_log_with_the_gateway_frames_replays_as_one_without_them() -> None:
    """A log recorded on a bus the service sent to (every gateway frame in it) takes the fast
    path and gives the same timeline as the sensors' frames alone."""
    from pywinch.diagnosis.replay import replay
    from tests.bus_faults_support import fault_frames

    frames = list(fault_frames("f3"))
    _, sent = _live_like(session(), frames)
    assert {f.name for _, f in sent} >= {"GW_Diagnosis", "GW_Integrity"}
    recorded = sorted(frames + [(t, f.frame_id, f.data) for t, f in sent], key=lambda f: f[0])
    alone, with_gateway = replay(session(), frames), replay(session(), recorded)
    assert with_gateway.fast
    key = [(e.time, e.kind, e.residuals, e.isolation) for e in alone.events]
    assert [(e.time, e.kind, e.residuals, e.isolation) for e in with_gateway.events] == key
