"""Alarm and heartbeat frames of the diagnosis gateway (dbc/winch.dbc: GW_Alarm, GW_Status).

- An alarm is raised when a residual's CUSUM crosses its threshold; it is latched until a
  GW_Ack acknowledges it (ack_mask 0 = everything, or a mask that meets the candidates; a
  repeated ack_counter is a duplicate and ignored). While latched, GW_Alarm is repeated at
  its cycle time; on acknowledge one frame with alarm_acknowledged = 1 is sent, the CUSUMs
  restart, and a fault that persists raises a new alarm.
- The ack policy (:class:`AckPolicy`, docs/diagnosis.md): an alarm raised again within the
  hold time after the acknowledge that cleared it has *re-latched* (the fault persists); it
  is *held* for the hold time from the re-latch: acknowledges in that time are counted and
  refused (the alarm stays latched and unacknowledged, alarm_held = 1). More GW_Ack frames
  than ``storm_acks`` within ``storm_window`` seconds is an *ack storm*: reported (events
  ``storm_of_acks`` / ``storm_ended``, alarm_ack_storm = 1) and, while it lasts, every
  acknowledge is counted and refused. A single acknowledge of a fault that does not come
  back clears it as before.
- A sensor message silent past its timeout raises the distinct ``sensor_lost`` status in
  GW_Alarm (severity warning) and in GW_Status.gw_sensors_lost; only the residuals that need
  it are suspended.
- GW_Status is the heartbeat, always sent at its cycle time.
- GW_Diagnosis (gateway_frames.py) carries the latched alarm's leading candidate, its
  confidence, the isolation state and the leader's size estimate: every cycle while an
  alarm is latched, at once when the leader, the isolation state or the latch changes, and
  once with diag_latched = 0 after an acknowledge. GW_Integrity carries the latest
  stream-integrity condition (``note_condition``) and the counts, every cycle.
All frames are encoded with cantools from the DBC.

The alarm stage sees only what it is handed: the isolation and sensor events (``update``),
GW_Ack frames (``handle_ack``) and, when it builds a frame, a ``DiagnosisStatus`` snapshot
from the ``status`` callable it was given (fired and above-threshold residuals, lost
streams, suspended residuals, frame counts). On an acknowledge the caller restarts the
detection (``Diagnoser.acknowledge``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from cantools.database.can import Database

from pywinch.contract import AlarmIsolation, AlarmSeverity, GwState, Message, Signal
from pywinch.dbc import SENSOR_MESSAGES, cycle_time_s
from pywinch.diagnosis.assembly import SensorEvent
from pywinch.diagnosis.decoder import decode_numbers
from pywinch.diagnosis.design import DiagnosisDesign
from pywinch.diagnosis.gateway_frames import (
    DiagnosisFrames,
    IntegrityFrames,
    OutFrame,
    diagnosis_key,
)
from pywinch.diagnosis.isolation import (
    ISOLATED,
    NO_FAULT,
    SENSOR_LOST,
    Isolation,
    IsolationEvent,
)
from pywinch.diagnosis.pipeline import DiagnosisStatus

__all__ = ["AckPolicy", "AckStats", "AlarmEvent", "AlarmManager", "OutFrame"]

SEVERITY_WARNING, SEVERITY_ALARM = int(AlarmSeverity.warning), int(AlarmSeverity.alarm)
#: The event of a sensor lost: the alarm_isolation outcome of that name.
SENSOR_LOST_EVENT = AlarmIsolation.sensor_lost.name


@dataclass(frozen=True)
class AckPolicy:
    """How GW_Ack frames are honoured (docs/diagnosis.md, ack policy).

    ``hold_time``: an alarm raised within this time after the acknowledge that cleared it
    has re-latched, and is held (acknowledges refused) for this time after the re-latch, in
    plant seconds (stretched by the session's time scale). ``storm_acks`` /
    ``storm_window``: more GW_Ack frames than ``storm_acks`` within ``storm_window``
    seconds of the bus's clock is an ack storm.
    """

    hold_time: float = 10.0
    storm_acks: int = 5
    storm_window: float = 10.0


@dataclass
class AckStats:
    """What the GW_Ack frames came to (the JSON summaries, ``pywinch diagnose``)."""

    received: int = 0  # every GW_Ack frame
    cleared: int = 0  # acknowledges that cleared a latched alarm
    ignored: int = 0  # duplicates (repeated ack_counter) and undecodable frames
    no_alarm: int = 0  # nothing latched, or a mask that does not meet the candidates
    refused_held: int = 0  # refused: the alarm re-latched and is held
    refused_storm: int = 0  # refused: during an ack storm
    relatched: int = 0  # alarms that re-latched within the hold time
    storms: int = 0  # ack storms reported

    def as_dict(self) -> dict[str, int]:
        """The counts by name."""
        return dict(self.__dict__)


@dataclass(frozen=True)
class AlarmEvent:
    """Something the operator should see on the timeline."""

    time: float
    # raised, updated, acknowledged, held, refused_ack, storm_of_acks, storm_ended,
    # sensor_lost, sensor_restored
    kind: str
    residuals: tuple[str, ...]
    isolation: Isolation
    sensors: tuple[str, ...] = ()


class AlarmManager:
    """Isolation and sensor events in; alarm events and GW_Alarm/GW_Status frames out."""

    def __init__(
        self,
        db: Database,
        design: DiagnosisDesign,
        residuals: Sequence[str],
        status: Callable[[], DiagnosisStatus],
        *,
        policy: AckPolicy | None = None,
        time_scale: float = 1.0,
        isolation: Callable[[], Isolation] | None = None,
    ) -> None:
        """``residuals``: the computed ones in design order (the order alarm events list
        them in); ``status``: the diagnosis snapshot for the frames (``Diagnoser.status``);
        ``policy``: the ack policy (default :class:`AckPolicy`); ``time_scale``: plant
        seconds per second of the frames' clock (a time-scaled virtual winch);
        ``isolation``: the diagnoser's isolation now with its latest ranking, cheap enough to
        ask after every frame (``Diagnoser.isolation``; default: from ``status``)."""
        self.db = db
        self.design = design
        self.residuals = tuple(residuals)
        self.status = status
        self.current_isolation = isolation if isolation is not None else self._status_isolation
        self.alarm_msg = db.get_message_by_name(Message.GW_ALARM)
        self.status_msg = db.get_message_by_name(Message.GW_STATUS)
        self.ack_msg = db.get_message_by_name(Message.GW_ACK)
        self.alarm_period = cycle_time_s(self.alarm_msg) or 0.1
        self.status_period = cycle_time_s(self.status_msg) or 0.1
        self.diagnosis = DiagnosisFrames(db)
        self.integrity = IntegrityFrames(db)
        dmsg, imsg = self.diagnosis.message, self.integrity.message
        self.diagnosis_period = (cycle_time_s(dmsg) if dmsg is not None else None) or 0.1
        self.integrity_period = (cycle_time_s(imsg) if imsg is not None else None) or 0.1
        self._next_diagnosis: float | None = None
        self._next_integrity: float | None = None
        self._diagnosis_sent: tuple[int, int, bool] | None = None  # diagnosis_key of the last
        self.latched = False
        self.acknowledged = False
        self.isolation = Isolation(NO_FAULT, (), ())
        self.events: list[AlarmEvent] = []
        self._lost_seen: set[str] = set()
        self._next_alarm: float | None = None
        self._next_status: float | None = None
        self._alarm_counter = 0
        self._status_counter = 0
        self._last_ack_counter: int | None = None
        self._pending: list[OutFrame] = []
        self.policy = policy if policy is not None else AckPolicy()
        scale = time_scale if time_scale > 0 else 1.0
        self.hold_time = self.policy.hold_time / scale  # on the frames' clock
        self.acks = AckStats()
        self.ack_storm = False
        self._ack_times: deque[float] = deque()
        self._now = 0.0
        self._cleared_at: float | None = None  # the last acknowledge that cleared an alarm
        self.hold_until: float | None = None  # a re-latched alarm is held until then
        self._refused_since_raise = 0
        self._refused_noted = False  # one refused_ack event per hold or storm
        self._notices: list[AlarmEvent] = []

    @property
    def acks_ignored(self) -> int:
        """GW_Ack frames ignored: duplicates and undecodable frames."""
        return self.acks.ignored

    @property
    def held(self) -> bool:
        """True while a re-latched alarm is held (acknowledges refused)."""
        return self.latched and self.hold_until is not None and self._now < self.hold_until

    # ---- state updates ---------------------------------------------------------------
    def update(
        self, now: float, isolations: Iterable[IsolationEvent], sensors: Iterable[SensorEvent]
    ) -> list[AlarmEvent]:
        """New isolation events (after detections) and sensor transitions; returns the new
        alarm events.

        Events are made per detection and per sensor transition, with the plant time at
        which they happened, so they do not depend on how often this is called (live: after
        every frame; offline: after every chunk of frames).
        """
        new: list[AlarmEvent] = []
        self._now = max(self._now, now)
        for ev in isolations:
            raised = not self.latched
            kind = "raised" if raised else "updated"
            self.latched = True
            self.acknowledged = False
            self.isolation = ev.isolation
            self._next_alarm = now  # send at once
            self._next_diagnosis = now
            fired = tuple(r for r in self.residuals if r in ev.fired)
            new.append(AlarmEvent(ev.time, kind, fired, ev.isolation))
            if not raised:
                continue
            cleared = self._cleared_at
            if cleared is not None and ev.time - cleared <= self.hold_time:
                # Back within the hold time of the acknowledge: the fault persists.
                self.hold_until = ev.time + self.hold_time
                self.acks.relatched += 1
                self._refused_noted = False
                new.append(AlarmEvent(ev.time, "held", fired, ev.isolation))
            else:
                self.hold_until = None
                self._refused_since_raise = 0
        storm_end = self._storm_check(now)
        if storm_end is not None:
            new.append(storm_end)
        for sensor in sensors:
            stream = sensor.stream
            if sensor.lost:
                self._lost_seen.add(stream)
                self.integrity.note(sensor.time, SENSOR_LOST_EVENT, (stream,))
                lost = Isolation(SENSOR_LOST, (), ())
                new.append(AlarmEvent(sensor.time, SENSOR_LOST_EVENT, (), lost, (stream,)))
                if not self.latched:
                    self._next_alarm = now
            else:
                self._lost_seen.discard(stream)
                new.append(
                    AlarmEvent(sensor.time, "sensor_restored", (), self.isolation, (stream,))
                )
        self.events.extend(new)
        return new

    def _storm_check(self, now: float) -> AlarmEvent | None:
        """Forget acknowledges older than the storm window; the ``storm_ended`` event
        when a storm is over."""
        while self._ack_times and self._ack_times[0] <= now - self.policy.storm_window:
            self._ack_times.popleft()
        if self.ack_storm and len(self._ack_times) <= self.policy.storm_acks:
            self.ack_storm = False
            self._refused_noted = False
            event = AlarmEvent(now, "storm_ended", (), self.isolation)
            self.events.append(event)
            return event
        return None

    def take_notices(self) -> list[AlarmEvent]:
        """The events ``handle_ack`` made besides ``acknowledged`` (``storm_of_acks``,
        ``refused_ack``), since the last call; they are in ``events`` too."""
        out, self._notices = self._notices, []
        return out

    def _notice(self, now: float, kind: str) -> None:
        fired = tuple(sorted(self.status().fired)) if self.latched else ()
        event = AlarmEvent(now, kind, fired, self.isolation)
        self.events.append(event)
        self._notices.append(event)

    def handle_ack(self, now: float, data: bytes) -> AlarmEvent | None:
        """A GW_Ack frame: acknowledge latched alarms (duplicates are ignored; a held alarm
        and an ack storm refuse it, see the module's docstring). Returns the
        ``acknowledged`` event, after which the caller restarts the detection; other events
        it made are in :meth:`take_notices`."""
        self._now = max(self._now, now)
        self.acks.received += 1
        self._ack_times.append(now)
        ended = self._storm_check(now)
        if ended is not None:
            self._notices.append(ended)
        if not self.ack_storm and len(self._ack_times) > self.policy.storm_acks:
            self.ack_storm = True
            self.acks.storms += 1
            self._refused_noted = False
            self._notice(now, "storm_of_acks")
            if self.latched:
                self._next_alarm = now  # show the storm at once
        try:
            sig = decode_numbers(self.ack_msg, data)
        except Exception:  # cantools raises several types for bad data
            self.acks.ignored += 1
            return None
        counter = int(sig[Signal.ack_counter])
        if counter == self._last_ack_counter:
            self.acks.ignored += 1
            return None
        self._last_ack_counter = counter
        mask = int(sig[Signal.ack_mask])
        if not self.latched or (mask and not mask & self.isolation.mask(self.design.faults)):
            self.acks.no_alarm += 1
            return None
        if self.held or self.ack_storm:
            if self.ack_storm:
                self.acks.refused_storm += 1
            else:
                self.acks.refused_held += 1
            self._refused_since_raise += 1
            if not self._refused_noted:
                self._refused_noted = True
                self._notice(now, "refused_ack")
            return None
        self.acks.cleared += 1
        self._cleared_at = now
        self.hold_until = None
        self.latched = False
        self.acknowledged = True
        # The frame that shows the acknowledge goes out at once, before anything re-latches.
        status = self.status()
        self._pending.append(self.alarm_frame(status))
        if self.diagnosis.message is not None:
            self._pending.append(self.diagnosis.frame(self.isolation, latched=False))
            self._diagnosis_sent = diagnosis_key(self.isolation, False)
        self.acknowledged = False
        event = AlarmEvent(now, "acknowledged", tuple(sorted(status.fired)), self.isolation)
        self.events.append(event)
        return event

    # ---- frames ------------------------------------------------------------------------
    def _bits(self, names: frozenset[str]) -> int:
        return sum(1 << i for i, r in enumerate(self.design.residuals) if r in names)

    def alarm_frame(self, status: DiagnosisStatus | None = None) -> OutFrame:
        """GW_Alarm for the current state (``status``: the snapshot, default taken now)."""
        st = status if status is not None else self.status()
        lost = bool(self._lost_seen)
        if self.latched or self.acknowledged:
            iso = self.isolation
            outcome, severity = iso.outcome, SEVERITY_ALARM
        elif lost:
            outcome, severity = SENSOR_LOST, SEVERITY_WARNING
        else:
            outcome, severity = NO_FAULT, int(AlarmSeverity.none)
        candidates = (
            self.isolation.mask(self.design.faults) if self.latched or self.acknowledged else 0
        )
        values: dict[str, int] = {
            Signal.alarm_held: int(self.held),
            Signal.alarm_ack_storm: int(self.ack_storm),
            Signal.alarm_acks_refused: min(self._refused_since_raise, 15),
            Signal.alarm_counter: self._alarm_counter,
            Signal.alarm_latched: int(self.latched),
            Signal.alarm_acknowledged: int(self.acknowledged),
            Signal.alarm_severity: severity,
            Signal.alarm_isolation: outcome,
            Signal.alarm_candidates: candidates,
            Signal.alarm_cusum_exceeded: self._bits(st.above),
            Signal.alarm_residuals_fired: self._bits(st.fired),
        }
        self._alarm_counter = (self._alarm_counter + 1) % 16
        return OutFrame(self.alarm_msg.frame_id, self.alarm_msg.encode(values), Message.GW_ALARM)

    def status_frame(self, status: DiagnosisStatus | None = None) -> OutFrame:
        """GW_Status, the heartbeat (``status``: the snapshot, default taken now)."""
        st = status if status is not None else self.status()
        lost = st.lost_streams
        state = GwState.degraded if self.degraded(st) else GwState.running
        values: dict[str, int] = {
            Signal.gw_counter: self._status_counter,
            Signal.gw_state: state,
            Signal.gw_sensors_lost: sum(1 << i for i, n in enumerate(SENSOR_MESSAGES) if n in lost),
            Signal.gw_residuals_suspended: self._bits(st.suspended),
            Signal.gw_frames_lost: min(st.frames_lost + st.rx_dropped, 65535),
            Signal.gw_frames_invalid: min(st.frames_invalid, 65535),
        }
        self._status_counter = (self._status_counter + 1) % 16
        return OutFrame(self.status_msg.frame_id, self.status_msg.encode(values), Message.GW_STATUS)

    def note_condition(self, time: float, kind: str, streams: Sequence[str] = ()) -> None:
        """A stream-integrity condition (an integrity event's kind, ``bus_gap`` of the live
        bus, ``bus_trouble``): the latest one GW_Integrity reports."""
        self.integrity.note(time, kind, streams)

    def _status_isolation(self) -> Isolation:
        return self.status().isolation

    def diagnosis_isolation(self) -> Isolation:
        """The latched alarm's isolation with the freshest ranking: the diagnoser's own
        while it is the same isolation (its leader, confidence and estimate follow every
        ranking, not only the ones that change the isolation)."""
        current = self.current_isolation()
        return current if current == self.isolation else self.isolation

    def diagnosis_frame(self) -> OutFrame:
        """GW_Diagnosis for the current state."""
        iso = self.diagnosis_isolation()
        self._diagnosis_sent = diagnosis_key(iso, self.latched)
        return self.diagnosis.frame(iso, self.latched)

    def degraded(self, status: DiagnosisStatus) -> bool:
        """GW_Status's ``degraded``: a stream lost, a bus-level condition being recovered
        from, or trouble on the live bus."""
        return bool(status.lost_streams or status.degraded or status.bus_trouble is not None)

    def integrity_frame(self, status: DiagnosisStatus | None = None) -> OutFrame:
        """GW_Integrity, the next page (``status``: the snapshot, default taken now)."""
        st = status if status is not None else self.status()
        return self.integrity.frame(st, self.degraded(st))

    def due(self, now: float) -> list[OutFrame]:
        """Frames due at ``now``: GW_Status every cycle, GW_Alarm while active."""
        self._now = max(self._now, now)
        out: list[OutFrame] = list(self._pending)
        self._pending.clear()
        status = None  # one snapshot for both frames
        if self._next_status is None or now >= self._next_status:
            status = self.status()
            out.append(self.status_frame(status))
            self._next_status = (self._next_status or now) + self.status_period
            if self._next_status <= now:
                self._next_status = now + self.status_period
        active = self.latched or bool(self._lost_seen) or self.ack_storm
        if active and (self._next_alarm is None or now >= self._next_alarm):
            out.append(self.alarm_frame(status))
            self._next_alarm = now + self.alarm_period
        if self.latched and self.diagnosis.message is not None:  # after every frame: cheap
            changed = diagnosis_key(self.diagnosis_isolation(), True) != self._diagnosis_sent
            if changed or self._next_diagnosis is None or now >= self._next_diagnosis:
                out.append(self.diagnosis_frame())
                self._next_diagnosis = now + self.diagnosis_period
        if self.integrity.message is not None and (
            self._next_integrity is None or now >= self._next_integrity
        ):
            status = status if status is not None else self.status()
            out.append(self.integrity_frame(status))
            self._next_integrity = (self._next_integrity or now) + self.integrity_period
            if self._next_integrity <= now:
                self._next_integrity = now + self.integrity_period
        return out

    @property
    def state_isolated(self) -> bool:
        """True once the latched alarm is isolated to one fault."""
        return self.latched and self.isolation.outcome == ISOLATED
