"""The ack policy of the diagnosis gateway (pywinch/diagnosis/alarms.py, docs/diagnosis.md):
a fault that persists after an acknowledge re-latches and is held for the hold time, acks
are counted, an ack storm is reported and cannot clear a persistent alarm, and a single
acknowledge of a transient fault still clears it.

The alarm stage alone (exact, event by event), a real plant's frames replayed through a
session with a GW_Ack every 100 ms, and the whole loop live on python-can's virtual bus: the
C++ plant hosted by ``pywinch.hil.serve``, the live diagnosis service (``run_live``), and a
peer that injects the fault and storms acknowledges. No assertion depends on timing.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from typing import Any

import can

from pywinch.dbc import default_dbc
from pywinch.diagnosis.alarms import AckPolicy, AlarmManager
from pywinch.diagnosis.design import load_calibration, load_design
from pywinch.diagnosis.detection import DetectionEvent
from pywinch.diagnosis.isolation import IsolationStage
from pywinch.diagnosis.live import run_live, settle_heap
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.pipeline import DiagnosisStatus
from pywinch.diagnosis.session import DiagnosisSession, Frame
from pywinch.hil import HostOptions, build_node, serve
from pywinch.plant import FaultEvent, Scenario

from .diagnosis_support import plant_frames, session

DB = default_dbc()
DESIGN = load_design()
ACK = DB.get_message_by_name("GW_Ack")
ALARM = DB.get_message_by_name("GW_Alarm")
DEPTH_ID = DB.get_message_by_name("Depth_Payload").frame_id


def _ack(counter: int, mask: int = 0) -> bytes:
    return ACK.encode({"ack_mask": mask, "ack_counter": counter % 16})


def _alarm(data: bytes) -> dict[str, Any]:
    decoded = ALARM.decode(data, decode_choices=False)
    assert isinstance(decoded, dict)
    return dict(decoded)


# ---- the alarm stage alone -----------------------------------------------------------------
class _Stage:
    """An AlarmManager fed detections by hand, with a fixed diagnosis snapshot."""

    def __init__(self, policy: AckPolicy | None = None) -> None:
        snap = DiagnosisStatus(
            frames=1, residuals=DESIGN.residuals, fired=frozenset({"r9"}), above=frozenset()
        )
        self.alarms = AlarmManager(DB, DESIGN, DESIGN.residuals, lambda: snap, policy=policy)
        self.iso = IsolationStage(DESIGN.signatures, DESIGN.faults)
        self.counter = 0

    def detect(self, t: float) -> list[str]:
        self.iso.acknowledge()
        isos = self.iso.update([DetectionEvent(t, "r9", 15.0, frozenset({"r9"}))])
        return [e.kind for e in self.alarms.update(t, isos, [])]

    def ack(self, t: float) -> tuple[bool, list[str]]:
        self.counter += 1
        event = self.alarms.handle_ack(t, _ack(self.counter))
        return event is not None, [e.kind for e in self.alarms.take_notices()]

    def frame(self, t: float) -> dict[str, Any]:
        frames = [f for f in self.alarms.due(t) if f.name == "GW_Alarm"]
        return _alarm(frames[-1].data)


def test_a_fault_back_within_the_hold_time_re_latches_and_is_held() -> None:
    st = _Stage(AckPolicy(hold_time=10.0, storm_acks=5, storm_window=10.0))
    assert st.detect(5.0) == ["raised"]
    assert st.ack(6.0) == (True, [])  # the first acknowledge clears it, as before
    assert not st.alarms.latched
    assert st.detect(6.5) == ["raised", "held"]  # back 0.5 s later: re-latched and held
    assert st.alarms.hold_until == 16.5
    frame = st.frame(6.5)
    assert (frame["alarm_latched"], frame["alarm_held"], frame["alarm_acknowledged"]) == (1, 1, 0)
    # Acknowledges within the hold are counted and refused: the alarm stays latched.
    assert st.ack(8.0) == (False, ["refused_ack"])
    assert st.ack(12.0) == (False, [])  # one refused_ack event per hold, the rest counted
    frame = st.frame(12.0)
    assert (frame["alarm_latched"], frame["alarm_held"], frame["alarm_acks_refused"]) == (1, 1, 2)
    assert st.alarms.acks.refused_held == 2 and st.alarms.acks.relatched == 1
    # After the hold an acknowledge clears it again (a new hold window opens).
    assert st.frame(16.6)["alarm_held"] == 0
    assert st.ack(16.6) == (True, [])
    assert not st.alarms.latched
    # Back after more than the hold time: a new alarm, not held.
    assert st.detect(30.0) == ["raised"]
    assert st.frame(30.0)["alarm_held"] == 0
    assert st.ack(31.0) == (True, [])
    assert st.alarms.acks.as_dict() == {
        "received": 5, "cleared": 3, "ignored": 0, "no_alarm": 0, "refused_held": 2,
        "refused_storm": 0, "relatched": 1, "storms": 0,
    }  # fmt: skip


def test_an_ack_storm_is_reported_refused_and_ends() -> None:
    st = _Stage(AckPolicy(hold_time=1.0, storm_acks=5, storm_window=10.0))
    assert st.detect(1.0) == ["raised"]
    results = [st.ack(2.0 + 0.1 * k) for k in range(5)]  # 5 acks in 10 s: not a storm
    assert results[0] == (True, []) and all(not ok for ok, _ in results[1:])
    assert [kinds for _, kinds in results[1:]] == [[], [], [], []]  # nothing latched: no_alarm
    assert st.detect(2.5) == ["raised", "held"]
    ok, kinds = st.ack(3.0)  # the sixth within 10 s
    assert not ok and kinds == ["storm_of_acks", "refused_ack"]
    assert st.alarms.ack_storm
    frame = st.frame(3.0)
    assert (frame["alarm_latched"], frame["alarm_ack_storm"]) == (1, 1)
    # The hold (1 s) is over, but the storm refuses every acknowledge while it lasts.
    for k in range(20):
        assert st.ack(4.0 + 0.1 * k) == (False, [])
    assert st.alarms.latched and st.alarms.acks.refused_storm == 21
    # No acknowledge for the storm window: the storm is over (reported at the next update).
    assert st.alarms.update(16.0, [], []) != []
    assert st.alarms.events[-1].kind == "storm_ended" and not st.alarms.ack_storm
    assert st.ack(16.0) == (True, [])  # an acknowledge after the storm clears it
    assert st.alarms.acks.storms == 1


def test_a_storm_without_an_alarm_is_shown_in_gw_alarm() -> None:
    st = _Stage()
    for k in range(6):
        st.ack(1.0 + 0.1 * k)
    assert st.alarms.ack_storm and not st.alarms.latched
    frame = st.frame(2.0)
    assert (frame["alarm_ack_storm"], frame["alarm_latched"], frame["alarm_severity"]) == (1, 0, 0)
    assert st.alarms.acks.no_alarm == 6


def test_the_hold_time_is_in_plant_seconds() -> None:
    snap = DiagnosisStatus(frames=1, residuals=DESIGN.residuals, fired=frozenset({"r9"}))
    alarms = AlarmManager(DB, DESIGN, DESIGN.residuals, lambda: snap, time_scale=0.2)
    assert alarms.hold_time == 50.0  # 10 plant seconds at a fifth of real time
    del alarms


# ---- a real plant's frames, replayed with an ack storm -----------------------------------
def _persistent_fault(onset: float) -> Scenario:
    """f3: +50 mA on i_a (thesis 5.7), a real fault the plant keeps until the end."""
    return Scenario(
        name="f3_bias", seed=5, profile={"kind": "lower_hoist"},
        faults=[FaultEvent("f3", "offset", 0.05, onset)],
    )  # fmt: skip


def _with_acks(frames: Iterable[Frame], times: Iterable[float]) -> list[Frame]:
    acks = [(t, ACK.frame_id, _ack(k + 1)) for k, t in enumerate(times)]
    return sorted([*frames, *acks], key=lambda f: f[0])


def _replay(s: DiagnosisSession, frames: list[Frame]) -> list[tuple[float, dict[str, Any]]]:
    """The GW_Alarm frames the session sends, with their time."""
    sent: list[tuple[float, dict[str, Any]]] = []
    for t, fid, data in frames:
        s.push(t, fid, data)
        if fid == DEPTH_ID:  # a depth frame completes samples
            s.step()
            sent += [(t, _alarm(f.data)) for f in s.due(t) if f.name == "GW_Alarm"]
    return sent


def test_an_ack_storm_does_not_clear_a_persistent_real_fault() -> None:
    frames = plant_frames(_persistent_fault(onset=3.0), 23.0)
    storm = [6.0 + 0.1 * k for k in range(150)]  # a GW_Ack every 100 ms for 15 s
    s = session()
    sent = _replay(s, _with_acks(frames, storm))
    during = [d for t, d in sent if storm[0] <= t <= storm[-1]]
    latched = sum(d["alarm_latched"] for d in during)
    assert len(during) >= 140 and latched >= 0.95 * len(during), (latched, len(during))
    assert any(d["alarm_ack_storm"] for d in during) and any(d["alarm_held"] for d in during)
    kinds = [e.kind for e in s.alarms.events]
    assert "storm_of_acks" in kinds and "held" in kinds
    acks = s.alarms.acks
    assert acks.received == 150 and acks.storms == 1 and acks.cleared <= 2
    assert acks.refused_held + acks.refused_storm >= 140


def test_one_ack_of_a_persistent_real_fault_still_re_raises_it() -> None:
    frames = plant_frames(_persistent_fault(onset=3.0), 9.0)
    s = session()
    sent = _replay(s, _with_acks(frames, [6.0]))
    after = [d for t, d in sent if t >= 6.0]
    assert after[0]["alarm_acknowledged"] == 1  # the acknowledge is shown
    assert after[-1]["alarm_latched"] == 1 and after[-1]["alarm_held"] == 1
    assert [e.kind for e in s.alarms.events].count("held") == 1
    assert s.alarms.acks.cleared == 1 and not s.alarms.ack_storm


# ---- live on the virtual bus: plant, diagnosis service, a peer storming acks ---------------
class _Loop:
    """The plant (``serve``) and the diagnosis service (``run_live``) in threads on one
    virtual bus; the peer bus of this thread sends and receives as a technician's tool."""

    def __init__(self, channel: str, duration: float) -> None:
        sc = Scenario(name="live", seed=5, profile={"kind": "lower_hoist"})
        self.node = build_node(sc, allow_fault_injection=True)
        self.session = DiagnosisSession(DB, DESIGN, load_calibration(), nominal_model())
        self.plant_bus = can.Bus(interface="virtual", channel=channel)
        self.diag_bus = can.Bus(interface="virtual", channel=channel)
        self.peer = can.Bus(interface="virtual", channel=channel)
        self.stop = threading.Event()
        self.plant = threading.Thread(
            target=serve,
            args=(self.plant_bus, self.node, HostOptions(duration=duration), self.stop),
        )
        self.diag = threading.Thread(target=self._diagnose)
        self.alarms: list[tuple[float, dict[str, Any]]] = []  # GW_Alarm frames received
        self.counter = 0

    def _diagnose(self) -> None:
        run_live(
            self.session,
            self.diag_bus,
            listen_only=False,
            should_stop=lambda: not self.plant.is_alive(),
        )

    def __enter__(self) -> _Loop:
        settle_heap()  # as pywinch demo: no start-up collection once the plant runs
        self.plant.start()
        self.diag.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.plant.join(timeout=60.0)
        self.diag.join(timeout=60.0)
        for bus in (self.plant_bus, self.diag_bus, self.peer):
            bus.shutdown()

    def pump(self, until: float | None = None, latched: bool = False) -> None:
        """Receive (keeping the GW_Alarm frames) for ``until`` wall seconds, or until a
        latched GW_Alarm when ``latched``."""
        end = time.monotonic() + (until if until is not None else 60.0)
        while time.monotonic() < end:
            assert self.diag.is_alive(), "the diagnosis service stopped"
            msg = self.peer.recv(timeout=0.05)
            if msg is None or msg.arbitration_id != ALARM.frame_id:
                continue
            decoded = _alarm(bytes(msg.data))
            self.alarms.append((time.monotonic(), decoded))
            if latched and decoded["alarm_latched"]:
                return
        assert until is not None, "no latched GW_Alarm within 60 s"

    def send(self, frame_id: int, data: bytes) -> None:
        self.peer.send(can.Message(arbitration_id=frame_id, is_extended_id=False, data=data))

    def ack(self) -> None:
        self.counter += 1
        self.send(ACK.frame_id, _ack(self.counter))

    def inject(self, mode: str, value: float) -> None:
        fi = DB.get_message_by_name("HIL_FaultInject")
        data = fi.encode(
            {"fi_fault": "f3", "fi_mode": mode, "fi_shape": "step", "fi_value": value,
             "fi_onset_delay": 0.0, "fi_ramp_time": 0.0},
        )  # fmt: skip
        self.send(fi.frame_id, data)


def test_live_ack_storm_keeps_a_persistent_alarm_latched() -> None:
    with _Loop("ack-storm", duration=40.0) as loop:
        loop.pump(until=3.0)
        loop.inject("offset", 0.05)
        loop.pump(latched=True)
        start, received = len(loop.alarms), loop.session.alarms.acks.received
        for _ in range(150):  # a GW_Ack every 100 ms for 15 s, fresh counters
            loop.ack()
            loop.pump(until=0.1)
        during = [d for _, d in loop.alarms[start:]]
        loop.stop.set()
    latched = sum(d["alarm_latched"] for d in during)
    assert len(during) >= 100 and latched >= 0.95 * len(during), (latched, len(during))
    assert any(d["alarm_ack_storm"] for d in during)
    acks = loop.session.alarms.acks
    assert acks.received - received == 150 and acks.storms >= 1
    assert "storm_of_acks" in [e.kind for e in loop.session.alarms.events]


def test_live_one_ack_clears_a_transient_fault() -> None:
    with _Loop("ack-transient", duration=30.0) as loop:
        loop.pump(until=3.0)
        loop.inject("offset", 0.05)
        loop.pump(latched=True)
        loop.inject("clear", 0.0)  # the fault goes away
        loop.pump(until=2.0)
        start = len(loop.alarms)
        loop.ack()
        loop.pump(until=12.0)  # longer than the hold time
        after = [d for _, d in loop.alarms[start:]]
        loop.stop.set()
    assert after and after[0]["alarm_acknowledged"] == 1 and after[0]["alarm_latched"] == 0
    assert not any(d["alarm_latched"] for d in after[1:])  # cleared, and it stays cleared
    acks = loop.session.alarms.acks
    assert acks.cleared == 1 and acks.relatched == 0 and acks.storms == 0
