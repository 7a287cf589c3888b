"""The diagnosis pipeline: its stages composed, the same live and offline.

    frames ─ assembly.py ─▶ Block ─ decoder.py ─▶ measurements ─ residuals.py ─▶
    ResidualBlock ─ detection.py ─▶ WindowResult, DetectionEvent ─ isolation.py ─▶
    IsolationEvent ─ (the session) ─▶ alarms.py ─▶ AlarmEvent, GW_Alarm/GW_Status

- assembly (``SampleAssembler``): frames → blocks of time-aligned samples, every value with
  its quality (rolling counters, lost/late/stale frames, LOST streams);
  ``StreamStatus`` turns the qualities into the LOST streams of a run of samples and
  ``SensorEvent``s when a stream is lost or back.
- decode (``MeasurementDecoder``): a block's payloads → measurement arrays (DBC units).
- residuals (``ResidualStage``): measurements → residual blocks; residuals that need a LOST
  stream are suspended, their filters restart when it comes back.
- detection (``DetectionStage``): decision windows, standardised window means, CUSUM (eq.
  4.9) → ``WindowResult``s and a ``DetectionEvent`` when a residual fires.
- isolation (``IsolationStage``): detection events → ``IsolationEvent``s: the fired set's
  structural candidates, ranked by the fault sensitivity table (``RankingStage``: the
  regressors fed like the residuals, ranked at every 5th window after the first detection),
  the bearing features removing the bearing candidates they contradict.
- alarms (``AlarmManager``, alarms.py) take the isolation and sensor events the session
  hands them (``Diagnoser.take_events``) and a ``DiagnosisStatus`` snapshot for the
  gateway frames; they never see the stages themselves.

The Diagnoser also reads the two non-sensor frames the diagnosis needs: the payload mass in
``Drive_Status`` (the model follows it) and ``HIL_FaultInject`` (recorded for the timeline).
A block is split where a stream is lost or back and where the payload mass changes, so that
suspensions, restarts and the model change happen at the same sample whatever the block
sizes.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
import numpy.typing as npt
from cantools.database.can import Database

from pywinch.contract import Message, Signal
from pywinch.diagnosis.assembly import (
    DRIVE_GROUP,
    LOST,
    SAME_RATE,
    SLOW,
    Block,
    SampleAssembler,
    SensorEvent,
    StreamStatus,
    block_slice,
    measurement_streams,
)
from pywinch.diagnosis.cusum import Cusum
from pywinch.diagnosis.decoder import MeasurementDecoder, decode_numbers
from pywinch.diagnosis.design import Calibration, DiagnosisDesign
from pywinch.diagnosis.detection import DetectionEvent, DetectionStage, WindowResult
from pywinch.diagnosis.estimation import Estimate, estimate
from pywinch.diagnosis.features import BearingFeatureStage, DefectSize, FeatureCalibration
from pywinch.diagnosis.integrity import (
    PASS,
    RESTART,
    SEGMENT,
    Admitted,
    IntegrityEvent,
    StreamIntegrity,
)
from pywinch.diagnosis.isolation import NO_FAULT, Isolation, IsolationEvent, IsolationStage
from pywinch.diagnosis.model import WinchModel
from pywinch.diagnosis.ranking import SETTLE, Ranking, RankingStage
from pywinch.diagnosis.residuals import GENERATORS, ResidualStage
from pywinch.diagnosis.sensitivity import SensitivityTable, load_sensitivity

__all__ = [
    "DetectionEvent",
    "Diagnoser",
    "DiagnosisStatus",
    "IsolationEvent",
    "SensorEvent",
    "WindowResult",
    "shipped_sensitivity",
]

FloatArray = npt.NDArray[np.float64]

_NO_FAULT = Isolation(NO_FAULT, (), ())
# Feature windows that start this long before the first detection speak for the fault (the
# change precedes its detection by at least one decision window).
FEATURE_LEAD = 0.2

#: Seconds GW_Status stays ``degraded`` after a bus-level condition (integrity.py).
DEGRADED_HOLD = 1.0


@dataclass(frozen=True)
class DiagnosisStatus:
    """A snapshot of the diagnosis now, for the gateway frames, the monitor and the CLI."""

    time: float = 0.0  # the frames' clock: the latest timestamp (live: run on when idle)
    start: float | None = None  # the first frame's timestamp
    frames: int = 0
    samples: int = 0
    frames_lost: int = 0  # missing according to the counters
    frames_invalid: int = 0  # wrong length, duplicated, reordered or stale
    frames_late: int = 0  # same-rate frames missing at the end of a log
    lost_by_message: Mapping[str, int] = field(default_factory=dict)
    lost_streams: tuple[str, ...] = ()  # sensor messages silent past their timeout now
    residuals: tuple[str, ...] = ()  # computed: the design's with all their measurements
    unavailable: tuple[str, ...] = ()  # the design's that lack a measurement
    suspended: frozenset[str] = frozenset()  # a stream they read is LOST
    warming_up: frozenset[str] = frozenset()  # filters restarted, not deciding yet
    fired: frozenset[str] = frozenset()  # fired since the last acknowledge
    above: frozenset[str] = frozenset()  # CUSUM above its threshold now
    cusum: Mapping[str, float] = field(default_factory=dict)  # max(g⁺, g⁻) now
    thresholds: Mapping[str, float] = field(default_factory=dict)
    isolation: Isolation = field(default=_NO_FAULT)  # of the fired residuals
    detections: int = 0  # detection events since the start
    # the integrity stage (integrity.py): conditions found by kind, frames it dropped (bad
    # timestamps, copies), the continuous segments so far, and whether the diagnosis is
    # recovering from a bus-level condition now (GW_Status.gw_state = degraded)
    integrity: Mapping[str, int] = field(default_factory=dict)
    frames_dropped: int = 0
    segments: int = 1
    samples_lost: int = 0  # drive samples that fell into the integrity stage's gaps (LOST)
    degraded: bool = False
    bus_trouble: str | None = None  # live: what is wrong with the bus now (None: nothing)
    rx_dropped: int = 0  # live: frames the receive queue dropped (SO_RXQ_OVFL)
    bus_gaps: int = 0  # live: outages and drops after which every filter restarted
    gap_samples: int = 0  # live: drive samples that fell into those gaps (LOST)

    def residual_state(self, residual: str) -> str:
        """``n/a`` (not computed), ``suspended``, ``warm-up`` or ``running``."""
        if residual not in self.residuals:
            return "n/a"
        if residual in self.suspended:
            return "suspended"
        return "warm-up" if residual in self.warming_up else "running"


@functools.cache
def shipped_sensitivity() -> SensitivityTable:
    """The shipped fault sensitivity table, read once per process."""
    return load_sensitivity()


def _has(db: Database, name: str) -> bool:
    return any(m.name == name for m in db.messages)


class Diagnoser:
    """Frames in; windows, detection, isolation and sensor events out (the stages composed)."""

    def __init__(
        self,
        db: Database,
        design: DiagnosisDesign,
        calibration: Calibration,
        model: WinchModel,
        *,
        available: set[str] | None = None,
        record: bool = False,
        perturb: dict[str, float] | None = None,
        capture: bool = False,
        time_scale: float = 1.0,
        feature_calibration: FeatureCalibration | None = None,
        sensitivity: SensitivityTable | None = None,
        ranking: bool = True,
    ) -> None:
        """``sensitivity``: the fault sensitivity table of the quantitative ranking
        (default the shipped one); ``ranking``: False isolates by the structure alone."""
        self.db = db
        self.design = design
        self.calibration = calibration
        missing = [r for r in design.residuals if r not in calibration.residuals]
        if missing:
            raise ValueError(f"calibration has no entry for residual(s) {', '.join(missing)}")
        self.assembler = SampleAssembler(db, time_scale=time_scale)
        self.integrity = StreamIntegrity(
            db, time_scale, (*DRIVE_GROUP, *SAME_RATE, *SLOW), DRIVE_GROUP
        )
        self.measurement_stream = measurement_streams(db)  # measurement -> message
        self.available = available if available is not None else set(self.measurement_stream)
        self.residuals = [
            r for r in design.residuals if set(GENERATORS[r].measurements) <= self.available
        ]
        self.stream_status = StreamStatus()
        # the measurements the service has, decoded per block
        self.decoder = MeasurementDecoder(db, (*DRIVE_GROUP, *SAME_RATE), self.available, perturb)
        self.residual_stage = ResidualStage(
            self.residuals, model, self.assembler.dt, self.measurement_stream
        )
        settling = {r: self.residual_stage.settling_time(r) for r in self.residuals}
        self.detector = DetectionStage(calibration, self.residuals, settling, self.assembler.dt)
        # the quantitative ranking: regressors fed like the residuals, window results kept
        self.ranking: RankingStage | None = None
        if ranking:
            table = sensitivity if sensitivity is not None else shipped_sensitivity()
            self.ranking = RankingStage(self.residuals, table, calibration, self.assembler.dt)
        self.isolator = IsolationStage(
            design.signatures, design.faults, self._rank if self.ranking is not None else None
        )
        # bearing features (defect / unbalance / probe bias) on the bearings' residual pairs
        self.features = BearingFeatureStage(
            self.residuals,
            model.N_b,
            model.k_cage,
            self.assembler.dt,
            settling,
            feature_calibration,
        )
        # the status snapshot's constant parts, shared by every snapshot (read-only)
        self._residuals = tuple(self.residuals)
        self._unavailable = tuple(r for r in design.residuals if r not in self.residuals)
        self._thresholds: Mapping[str, float] = MappingProxyType(
            {r: c.threshold for r, c in self.detector.cusums.items()}
        )
        self.record = record
        self.windows: list[WindowResult] = []  # every window, if ``record``
        # called with every run's windows (a summary kept without keeping them: replay)
        self.window_sink: Callable[[list[WindowResult]], None] | None = None
        self.last_window: WindowResult | None = None
        self.capture = capture
        self.captured: list[dict[str, FloatArray]] = []  # decoded measurement blocks
        self.detections: list[DetectionEvent] = []
        self.isolations: list[IsolationEvent] = []
        self.injections: list[tuple[float, dict[str, float | str]]] = []
        self._taken = (0, 0)  # isolation and sensor events handed out by take_events
        self._integrity_taken = 0
        # the bus's condition, as the live loop reports it (pywinch.link.BusLink)
        self.bus_trouble: str | None = None
        self.rx_dropped = 0
        self.bus_gaps = 0
        self.gap_samples = 0
        status = (
            db.get_message_by_name(Message.DRIVE_STATUS) if _has(db, Message.DRIVE_STATUS) else None
        )
        self._status_msg = status
        inject = (
            db.get_message_by_name(Message.HIL_FAULT_INJECT)
            if _has(db, Message.HIL_FAULT_INJECT)
            else None
        )
        self._inject_msg = inject

    # ---- input -------------------------------------------------------------------------
    def push(self, timestamp: float, frame_id: int, data: bytes | bytearray) -> None:
        """One received frame (call ``process`` to run the completed samples). It passes the
        integrity stage first, which may hold it, drop it, or start a new segment."""
        admitted = self.integrity.push(timestamp, frame_id, bytes(data))
        if len(admitted) == 1 and admitted[0][3] == PASS:  # the common case
            self._push(admitted[0][0], admitted[0][1], admitted[0][2])
            return
        self._admit(admitted)

    def _admit(self, admitted: list[Admitted]) -> None:
        """Frames the integrity stage hands on, with its actions for the assembler."""
        for t, fid, d, action in admitted:
            if action == SEGMENT:
                self._new_segment()
            elif action == RESTART:
                self.assembler.restart_stream(fid)
            self._push(t, fid, d)

    def _new_segment(self) -> None:
        """A segment boundary: the samples so far run with the filters as they are, then
        every residual's filters and CUSUM restart with their warm-up."""
        self.process()
        self.assembler.new_segment()
        self.process()
        self.residual_stage.restart_all()

    def _push(self, timestamp: float, frame_id: int, data: bytes) -> None:
        self.assembler.push(timestamp, frame_id, data)
        if self._status_msg is not None and frame_id == self._status_msg.frame_id:
            self._drive_status(data)
        elif self._inject_msg is not None and frame_id == self._inject_msg.frame_id:
            self.note_injection(timestamp, data)

    def note_injection(self, timestamp: float, data: bytes | bytearray) -> None:
        """Record a fault-injection frame seen on the bus (for the timeline and plots)."""
        if self._inject_msg is not None:
            try:
                sig = self._inject_msg.decode(bytes(data))
            except Exception:  # a malformed injection frame is only not shown
                return
            if isinstance(sig, dict):
                self.injections.append(
                    (
                        timestamp,
                        {k: v if isinstance(v, int | float) else str(v) for k, v in sig.items()},
                    )
                )

    def _drive_status(self, data: bytes | bytearray) -> None:
        """The drive reports the payload mass it is configured for: the model follows it."""
        assert self._status_msg is not None
        try:
            mass = decode_numbers(self._status_msg, bytes(data))[Signal.drive_payload_mass]
        except Exception:  # wrong length etc.: counted by nobody else, ignored here
            return
        # From the next drive sample on (the status frame follows its tick's frames),
        # whatever the block sizes: applied by sample index in the residual stage.
        self.residual_stage.schedule_mass(self.assembler.samples_completed, mass)

    def feed(self, frames: Iterable[tuple[float, int, bytes]], chunk: int = 4096) -> None:
        """Many frames at once (offline): pushed and processed in chunks."""
        for n, (t, fid, data) in enumerate(frames, 1):
            self.push(t, fid, data)
            if n % chunk == 0:
                self.process()
        self.process(flush=True)

    # ---- processing ----------------------------------------------------------------------
    def process(self, flush: bool = False) -> list[WindowResult]:
        """Run every completed sample through the pipeline; returns finished windows."""
        if flush:
            self._admit(self.integrity.flush())
        block = self.assembler.pop(flush=flush)
        if block is None:
            return []
        return self._run_block(block)

    def run_block(
        self,
        block: Block,
        chunk: int = 10000,
        progress: Callable[[float], None] | None = None,
    ) -> list[WindowResult]:
        """Run an already assembled block (the offline fast path, bulk.py); ``progress``
        gets the fraction done after each chunk."""
        out: list[WindowResult] = []
        for k in range(0, len(block), chunk):
            part = block_slice(block, k, k + chunk)
            self.assembler.stats.samples += len(part)
            out += self._run_block(part)
            if progress is not None:
                progress(min(1.0, (k + chunk) / len(block)))
        return out

    def _run_block(self, block: Block) -> list[WindowResult]:
        """Split a block where a stream is lost or comes back or the payload mass changes,
        so that suspending and restarting residuals happens at the same sample whatever the
        block sizes."""
        mass_cuts = self.residual_stage.mass_cuts(len(block))
        if not mass_cuts and all(
            q.max() < LOST or bool((q == LOST).all()) for q in block.quality.values()
        ):
            return self._run_part(block)  # the common case: nothing to split at
        lost = np.zeros(len(block), dtype=np.int64)
        for bit, stream in enumerate(sorted(block.quality)):
            lost |= (block.quality[stream] == LOST).astype(np.int64) << bit
        cuts = sorted({0, *(np.flatnonzero(np.diff(lost)) + 1).tolist(), *mass_cuts, len(block)})
        out: list[WindowResult] = []
        for a, b in itertools.pairwise(cuts):
            if a == b:
                continue
            part = block if (a, b) == (0, len(block)) else block_slice(block, a, b)
            out += self._run_part(part)
        return out

    def _run_part(self, part: Block) -> list[WindowResult]:
        meas = self.decoder.decode(part)
        if self.capture:
            self.captured.append(meas)
        quality = self.stream_status.update(part)
        residuals = self.residual_stage.run(part, meas, quality)
        closed = (
            self.features.push(
                residuals.time, residuals.values, residuals.bad, residuals.restarted, meas
            )
            if self.features.bearings
            else []
        )
        windows, detections = self.detector.push(residuals)
        boundaries = (
            self.ranking.push(
                meas,
                self.residual_stage.model,
                residuals.restarted,
                [(w.time, w.raw) for w in windows],
            )
            if self.ranking is not None
            else []
        )
        if detections:
            self.detections += detections
        if closed or boundaries:
            self._isolate_in_time_order(detections, [w.time for w in closed], boundaries)
        elif detections:
            self.isolations += self.isolator.update(detections)
        if windows:
            if self.record:
                self.windows.extend(windows)
            if self.window_sink is not None:
                self.window_sink(windows)
            self.last_window = windows[-1]
        return windows

    def _rank(
        self, candidates: tuple[str, ...], first: float, now: float
    ) -> tuple[Ranking, dict[str, Estimate]] | None:
        """The ranking of ``candidates`` on the evidence from SETTLE s after the first
        detection (the onset transient settled) up to ``now``, and every ranked
        candidate's size now."""
        assert self.ranking is not None
        ranked = self.ranking.rank(candidates, first + SETTLE, now)
        if ranked is None:
            return None
        ranking, ev = ranked
        dt = float(ev.time[-1] - ev.time.mean())
        table = self.ranking.table.faults
        model = self.residual_stage.model
        return ranking, {f: estimate(ranking.fits[f], table[f], model, dt) for f in ranking.ranked}

    def _isolate_in_time_order(
        self,
        detections: list[DetectionEvent],
        window_times: list[float],
        boundaries: Sequence[float] = (),
    ) -> None:
        """Detections, closed feature windows and the ranking's batch boundaries of one run
        of samples, in the order of their times (so that the isolation does not depend on
        how the samples were split into blocks: live and offline give the same events)."""
        events = sorted(
            [(d.time, 0, k) for k, d in enumerate(detections)]
            + [(t, 1, k) for k, t in enumerate(window_times)]
            + [(t, 2, k) for k, t in enumerate(boundaries)]
        )
        for time, kind, k in events:
            if kind == 0:
                self.isolations += self.isolator.update([detections[k]])
            elif kind == 2:
                self.isolations += self.isolator.rerank(time)
            self._refine_with_features(time)

    def _refine_with_features(self, time: float) -> None:
        """Remove the bearing candidates the feature windows closed by ``time`` reject."""
        iso = self.isolator
        if iso.first_detection is None:
            return
        bearing = [f for f in iso.base.candidates if f in self.features.faults()]
        if not bearing:
            return
        since = iso.first_detection - FEATURE_LEAD
        verdicts = self.features.verdicts(bearing, since, until=time)
        rejected = {v.fault: v.reason for v in verdicts if v.rejected}
        sizes = {
            f: self._defect_estimate(d)
            for f, d in self.features.defect_sizes(bearing, since, until=time).items()
        }
        self.isolations += iso.refine(time, rejected, sizes)

    def _defect_estimate(self, size: DefectSize) -> Estimate:
        """A race defect's size from the bearing features, as the ranking's estimates."""
        quantity, unit = size.fault, "mm"
        if self.ranking is not None and size.fault in self.ranking.table.faults:
            fs = self.ranking.table.faults[size.fault]
            quantity, unit = fs.quantity, fs.report_unit
        return Estimate(
            size.fault,
            quantity,
            unit,
            size.value,
            size.two_sigma,
            size.trend_per_min,
            size.trend_two_sigma,
        )

    # ---- outputs and state ---------------------------------------------------------------
    def take_integrity_events(self) -> list[IntegrityEvent]:
        """The integrity stage's events since the last call (for the timeline)."""
        events = self.integrity.events
        seen, self._integrity_taken = self._integrity_taken, len(events)
        return events[seen:]

    def take_events(self) -> tuple[list[IsolationEvent], list[SensorEvent]]:
        """The isolation and sensor events since the last call (for the alarm stage)."""
        seen_iso, seen_sensor = self._taken
        sensor = self.stream_status.events
        self._taken = (len(self.isolations), len(sensor))
        return self.isolations[seen_iso:], sensor[seen_sensor:]

    def bus_gap(self, samples: int) -> None:
        """The bus delivered nothing for ``samples`` drive samples (an outage, or frames the
        receive queue dropped) before the next frame pushed: those samples are LOST, every
        filter and CUSUM restarts with its warm-up at the first sample after the gap (the
        caller has run the samples before it), so the jump across it is never a fault."""
        self.bus_gaps += 1
        self.gap_samples += samples
        self.residual_stage.restart_all()

    def isolation(self) -> Isolation:
        """Isolation of the residuals fired so far."""
        return self.isolator.current

    def acknowledge(self) -> None:
        """Clear the fired set and restart the CUSUMs (after GW_Ack)."""
        self.detector.acknowledge()
        self.isolator.acknowledge()

    def above_now(self) -> set[str]:
        """Residuals whose CUSUM is above threshold now."""
        return self.detector.above()

    def status(self) -> DiagnosisStatus:
        """A snapshot of the diagnosis now (cheap enough for every gateway frame)."""
        asm = self.assembler
        st = asm.stats
        det = self.detector
        cusum: dict[str, float] = {}
        above: list[str] = []
        for r, c in det.cusums.items():
            value = cusum[r] = c.g_pos if c.g_pos > c.g_neg else c.g_neg  # Cusum.value
            if value > c.threshold:
                above.append(r)
        return DiagnosisStatus(
            time=asm.now,
            start=asm.first_time,
            frames=st.frames,
            samples=st.samples,
            frames_lost=st.lost,
            frames_invalid=st.invalid,
            frames_late=st.late,
            lost_by_message=dict(st.lost_by_message),
            lost_streams=tuple(asm.lost_streams()),
            residuals=self._residuals,
            unavailable=self._unavailable,
            suspended=self.residual_stage.suspended,
            warming_up=det.warming_up(),
            fired=frozenset(det.fired),
            above=frozenset(above),
            cusum=cusum,
            thresholds=self._thresholds,
            isolation=self.isolator.current,
            detections=len(self.detections),
            integrity=dict(self.integrity.stats.events),
            frames_dropped=self.integrity.stats.dropped,
            segments=self.integrity.stats.segments,
            samples_lost=self.integrity.stats.samples_lost,
            degraded=self._degraded(asm.now, det),
            bus_trouble=self.bus_trouble,
            rx_dropped=self.rx_dropped,
            bus_gaps=self.bus_gaps,
            gap_samples=self.gap_samples,
        )

    def _degraded(self, now: float, det: DetectionStage) -> bool:
        """A bus-level condition in the last ``DEGRADED_HOLD`` seconds, or a segment
        boundary whose restarted residuals are still warming up."""
        events = self.integrity.events
        if not events:
            return False
        last = events[-1]
        if now - last.time < DEGRADED_HOLD:
            return True
        return self.integrity.stats.segments > 1 and bool(det.warming_up())

    # ---- the stages' state under the names it had before the split ------------------------
    @property
    def dt(self) -> float:
        """The sample time [s] (the drive's tick)."""
        return self.assembler.dt

    @property
    def window(self) -> int:
        """Samples per decision window."""
        return self.detector.window

    @property
    def model(self) -> WinchModel:
        """The model the residuals use now (its payload mass follows the drive)."""
        return self.residual_stage.model

    @property
    def cusums(self) -> dict[str, Cusum]:
        """Each computed residual's CUSUM."""
        return self.detector.cusums

    @property
    def fired(self) -> set[str]:
        """Residuals fired since the last acknowledge."""
        return self.detector.fired

    @property
    def suspended(self) -> frozenset[str]:
        """Residuals suspended now (a stream they read is LOST)."""
        return self.residual_stage.suspended

    @property
    def warmup(self) -> dict[str, int]:
        """Windows each residual still waits before it decides."""
        return self.detector.warmup

    @property
    def sensor_events(self) -> list[SensorEvent]:
        """Every sensor lost/back event so far."""
        return self.stream_status.events
