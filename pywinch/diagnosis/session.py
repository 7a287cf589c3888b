"""The diagnosis session: frames in, alarm events and gateway frames out.

The live service (:mod:`pywinch.diagnosis.live`) and the offline replay
(:mod:`pywinch.diagnosis.replay`) push frames with their timestamps into the same
:class:`DiagnosisSession`, whose :class:`Diagnoser` and :class:`AlarmManager` use those
timestamps as the clock, so a log replayed offline gives exactly the alarms the live
service raised on the same frames. The session hands the diagnoser's isolation and sensor
events to the alarm manager (``update``) and restarts the detection on an acknowledge;
``status()`` is the snapshot the CLI and the monitor show.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque

from cantools.database.can import Database

from pywinch.contract import IntegCondition, Message
from pywinch.diagnosis.alarms import AlarmEvent, AlarmManager, OutFrame
from pywinch.diagnosis.design import Calibration, DiagnosisDesign
from pywinch.diagnosis.features import FeatureCalibration, load_feature_calibration
from pywinch.diagnosis.mapping import BusAdapter
from pywinch.diagnosis.model import WinchModel
from pywinch.diagnosis.pipeline import Diagnoser, DiagnosisStatus, WindowResult

__all__ = ["DiagnosisSession", "Frame"]

Frame = tuple[float, int, bytes]

_SENT_KEPT = 4096  # recent gateway frames a session keeps for inspection


class DiagnosisSession:
    """Diagnoser + alarm manager; frames in, events and gateway frames out."""

    def __init__(
        self,
        db: Database,
        design: DiagnosisDesign,
        calibration: Calibration,
        model: WinchModel,
        *,
        available: set[str] | None = None,
        record: bool = False,
        time_scale: float = 1.0,
        feature_calibration: FeatureCalibration | None = None,
    ) -> None:
        """``feature_calibration``: the bearing features' (default: the shipped one)."""
        self.db = db
        self.time_scale = time_scale
        self.design = design
        self.diag = Diagnoser(
            db,
            design,
            calibration,
            model,
            available=available,
            record=record,
            time_scale=time_scale,
            feature_calibration=(
                feature_calibration
                if feature_calibration is not None
                else load_feature_calibration()
            ),
        )
        self.alarms = AlarmManager(
            db,
            design,
            self.diag.residuals,
            self.diag.status,
            time_scale=time_scale,
            isolation=self.diag.isolation,
        )
        self.ack_id = db.get_message_by_name(Message.GW_ACK).frame_id
        # The gateway frames handed out by due(), the recent ones kept (a service runs for
        # months: an unbounded list would grow by every status frame) and all counted.
        self.sent: deque[tuple[float, OutFrame]] = deque(maxlen=_SENT_KEPT)
        self.sent_count: Counter[str] = Counter()
        self.now = 0.0
        self.first_time: float | None = None  # timestamp of the first frame diagnosed
        self._clock = -math.inf  # the integrity stage's clock at the last frame
        self.heard_at = time.monotonic()  # when the last frame was pushed (for ``idle``)
        self.adapter: BusAdapter | None = None  # a vendor bus mapped onto the contract
        # The design's residuals not computed (a reduced sensor set the user asked for),
        # each with the measurements it lacks: the commands print them (config.py).
        self.not_computed: dict[str, tuple[str, ...]] = {}

    def not_computed_note(self) -> str | None:
        """One line naming the residuals not computed and what they lack (None: all are)."""
        if not self.not_computed:
            return None
        parts = [f"{r} (no {', '.join(ms)})" for r, ms in self.not_computed.items()]
        return f"not computed, for the reduced sensor set: {'; '.join(parts)}"

    def push(self, timestamp: float, frame_id: int, data: bytes) -> list[AlarmEvent]:
        """One frame; returns the alarm events it caused."""
        self.heard_at = time.monotonic()
        if self.adapter is not None:
            events: list[AlarmEvent] = []
            for t, fid, d in self.adapter.translate(timestamp, frame_id, data):
                events += self._push(t, fid, d)
            return events
        return self._push(timestamp, frame_id, data)

    def _push(self, timestamp: float, frame_id: int, data: bytes) -> list[AlarmEvent]:
        if frame_id == self.ack_id:
            if math.isfinite(timestamp):
                self.now = max(self.now, timestamp)
            _, before = self.step()  # everything up to the acknowledge counts as acknowledged
            event = self.alarms.handle_ack(timestamp, data)
            notices = self.alarms.take_notices()  # ack storm, refused acknowledge
            if event is None:
                return [*before, *notices]
            self.diag.acknowledge()  # the fired set cleared, the CUSUMs restart
            return [*before, *notices, event]
        self.diag.push(timestamp, frame_id, data)
        clock = self.diag.integrity.clock  # the integrity stage's: bad timestamps left out
        if clock is not None:
            if self.first_time is None:
                self.first_time = clock
            # the clock goes back only at a segment boundary (a second log joined on)
            self.now = clock if clock < self._clock else max(self.now, clock)
            self._clock = clock
        return []

    def step(self, flush: bool = False) -> tuple[list[WindowResult], list[AlarmEvent]]:
        """Run the completed samples; new windows and alarm events."""
        windows = self.diag.process(flush=flush)
        return windows, self.update(windows[-1].time if windows else self.now)

    def update(self, now: float) -> list[AlarmEvent]:
        """Hand the diagnoser's new isolation and sensor events to the alarm manager (after
        samples were run outside ``step``: the offline fast path); the new alarm events."""
        integrity: list[AlarmEvent] = []
        for ev in self.diag.take_integrity_events():
            self.alarms.note_condition(ev.time, ev.kind, ev.streams)  # GW_Integrity
            integrity.append(AlarmEvent(ev.time, ev.kind, (), self.alarms.isolation, ev.streams))
        self.alarms.events.extend(integrity)
        isolations, sensors = self.diag.take_events()
        return integrity + self.alarms.update(now, isolations, sensors)

    def status(self) -> DiagnosisStatus:
        """The diagnosis now: streams, residual states, CUSUMs, isolation, frame counts."""
        return self.diag.status()

    def idle(self) -> None:
        """Live, nothing received just now: run the frames' clock on by the time since the
        last frame (whatever the timestamps' base: the kernel's clock, a log's), so that
        nodes silent since then count as lost in the status (GW_Status, the monitor)."""
        self.diag.assembler.advance(self.now + (time.monotonic() - self.heard_at))

    def bus_gap(self, start: float, end: float, dropped: int = 0) -> list[AlarmEvent]:
        """Live: the bus delivered nothing from ``start`` to ``end`` (the frames' timestamps
        of the last frame before and the first after an outage), or its receive queue
        dropped ``dropped`` frames between them. Call it before pushing the frame at
        ``end``. The samples of the gap are LOST and the diagnosis restarts after it (the
        filters and CUSUMs warm up again): a bus outage is never a fault. A gap shorter
        than two drive ticks without drops changes nothing (frames' normal spacing)."""
        self.diag.rx_dropped += dropped
        ticks = (end - start) * self.time_scale / self.diag.dt
        if dropped == 0 and ticks < 2.0:
            return []
        _, events = self.step()  # the samples before the gap run as they were
        self.diag.bus_gap(max(0, round(ticks) - 1))
        self.alarms.note_condition(end, IntegCondition.bus_gap.name)  # GW_Integrity: the whole bus
        return events

    def bus_condition(self, trouble: str | None) -> None:
        """Live: what is wrong with the bus now (``None``: nothing); GW_Status shows
        ``degraded`` while it is not ``None``, GW_Integrity the condition ``bus_trouble``."""
        if trouble is not None and self.diag.bus_trouble is None:
            self.alarms.note_condition(self.now, IntegCondition.bus_trouble.name)
        self.diag.bus_trouble = trouble

    def due(self, now: float | None = None) -> list[OutFrame]:
        """Gateway frames due now (the caller sends them, unless listen-only)."""
        t = self.now if now is None else now
        frames = self.alarms.due(t)
        for f in frames:
            self.sent.append((t, f))
            self.sent_count[f.name] += 1
        return frames
