"""The diagnosis and integrity frames of the gateway (dbc/winch.dbc: GW_Diagnosis, GW_Integrity).

- **GW_Diagnosis** carries what the timeline and the JSON records say of the latched alarm:
  the quantitative ranking's leading candidate (the multiplexer ``diag_fault``, 1..15, 0 =
  none named), its confidence, the isolation state, and the leading fault's size estimate
  θ̂ in the fault's own unit with its 2σ and its trend per minute (``diag_fk_value``,
  ``_sigma2``, ``_trend`` on page k, each scaled for that fault's unit and range in the
  DBC). The estimate is θ in the unit of the sensitivity table (Ω, A, rad, µm, m,
  fractions, N, N·m·s/rad), not the timeline's report unit (mA, µrad, %): the DBC's
  scaling turns the raw bits into that unit for any decoder. Values beyond a signal's
  range are sent at its limit. Race defects (f5, f14) are not estimated: their pages
  carry no estimate signals, ``diag_estimated`` = 0.
- **GW_Integrity** carries the stream-integrity stage's findings: the latest condition
  (``integ_condition``: the kinds of :mod:`pywinch.diagnosis.integrity`, a sensor lost, a
  live bus gap or bus trouble), whether the gateway still recovers from it (GW_Status
  degraded), the streams it affects, and counts since the start on three pages in turn.

Both are encoded with cantools from the DBC; a DBC without them (an older or a vendor's
contract) simply does not get them. :class:`pywinch.diagnosis.alarms.AlarmManager` decides
when they are sent.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from cantools.database.can import Database, Message
from cantools.database.can import Signal as DbcSignal

from pywinch.contract import IntegCondition, Signal
from pywinch.contract import Message as BusMessage
from pywinch.dbc import SENSOR_MESSAGES
from pywinch.diagnosis.isolation import Isolation
from pywinch.diagnosis.pipeline import DiagnosisStatus

__all__ = [
    "DiagnosisFrames",
    "IntegrityFrames",
    "OutFrame",
    "diagnosis_key",
]

#: The integrity conditions that count as a gap of the samples (GW_Integrity page 0).
GAP_KINDS = (IntegCondition.bus_gap.name, IntegCondition.tick_gap.name)
#: GW_Integrity's pages (its multiplexer's values), sent in turn.
INTEGRITY_PAGES = 3


@dataclass(frozen=True)
class OutFrame:
    """A frame the gateway sends."""

    frame_id: int
    data: bytes
    name: str


def _message(db: Database, name: str) -> Message | None:
    return next((m for m in db.messages if m.name == name), None)


def _clamped(sig: DbcSignal, value: float) -> float:
    """``value`` within the signal's DBC range (a saturating field)."""
    lo = float(sig.minimum) if sig.minimum is not None else -math.inf
    hi = float(sig.maximum) if sig.maximum is not None else math.inf
    return min(max(value, lo), hi)


def _fault_number(fault: str | None) -> int:
    """``f3`` → 3; None (or no fault name) → 0."""
    if fault is None or not fault.startswith("f") or not fault[1:].isdigit():
        return 0
    return int(fault[1:])


def diagnosis_key(iso: Isolation, latched: bool) -> tuple[int, int, bool]:
    """What makes a new GW_Diagnosis due at once when it changes: the leading candidate,
    the isolation state and the latch (a new estimate waits for the next cycle)."""
    return (_fault_number(iso.leading), iso.outcome, latched)


class DiagnosisFrames:
    """GW_Diagnosis for an isolation (its leader, confidence and the leader's estimate)."""

    def __init__(self, db: Database) -> None:
        """``db``: the contract; without GW_Diagnosis, :attr:`message` is None."""
        self.message = _message(db, BusMessage.GW_DIAGNOSIS)
        self._counter = 0
        # each page's estimate signals by their role (value, sigma2, trend)
        self._pages: dict[int, dict[str, DbcSignal]] = {}
        if self.message is not None:
            for sig in self.message.signals:
                for page in sig.multiplexer_ids or ():
                    role = sig.name.rsplit("_", 1)[-1]
                    self._pages.setdefault(page, {})[role] = sig

    def values(self, iso: Isolation, latched: bool) -> dict[str, float]:
        """The frame's signal values (physical) for ``iso``; the counter not included."""
        page = _fault_number(iso.leading)
        if page not in range(16):
            page = 0
        conf = iso.confidence if iso.confidence is not None else 0.0
        values: dict[str, float] = {
            Signal.diag_fault: page,
            Signal.diag_isolation: iso.outcome,
            Signal.diag_confidence: min(max(conf, 0.0), 1.0) if math.isfinite(conf) else 0.0,
            Signal.diag_latched: int(latched),
            Signal.diag_estimated: 0,
        }
        signals = self._pages.get(page, {})
        est = iso.estimate
        theta: dict[str, float] = {}
        if est is not None and est.estimated and est.fault == iso.leading:
            theta = {"value": est.theta, "sigma2": est.theta_two_sigma, "trend": est.theta_trend}
        usable = bool(signals) and bool(theta) and all(math.isfinite(v) for v in theta.values())
        values[Signal.diag_estimated] = int(usable)
        for role, sig in signals.items():
            values[sig.name] = _clamped(sig, theta[role]) if usable else 0.0
        return values

    def frame(self, iso: Isolation, latched: bool) -> OutFrame:
        """The next GW_Diagnosis frame (the rolling counter goes on)."""
        assert self.message is not None
        values = self.values(iso, latched)
        values[Signal.diag_counter] = self._counter
        self._counter = (self._counter + 1) % 16
        data = self.message.encode(values, strict=False)
        return OutFrame(self.message.frame_id, data, BusMessage.GW_DIAGNOSIS)


class IntegrityFrames:
    """GW_Integrity: the latest integrity condition and the counts, pages in turn."""

    def __init__(self, db: Database) -> None:
        """``db``: the contract; without GW_Integrity, :attr:`message` is None."""
        self.message = _message(db, BusMessage.GW_INTEGRITY)
        self.condition = IntegCondition.none
        self.condition_time: float | None = None
        self.streams: tuple[str, ...] = ()
        self.sensors_lost = 0  # sensor streams lost, counted per loss
        self._counter = 0
        self._page = 0

    def note(self, time: float, kind: str, streams: Iterable[str] = ()) -> None:
        """A condition happened at ``time`` (an integrity event's kind, ``sensor_lost``,
        ``bus_gap`` of the live bus, ``bus_trouble``): it is the latest from now on."""
        if kind not in IntegCondition.__members__:
            return
        self.condition = IntegCondition[kind]
        self.condition_time = time
        self.streams = tuple(streams)
        if kind == IntegCondition.sensor_lost.name:
            self.sensors_lost += 1

    def values(self, status: DiagnosisStatus, active: bool, page: int) -> dict[str, float]:
        """The signal values of ``page`` for the diagnosis ``status``; no counter."""
        counts = status.integrity
        mask = sum(1 << i for i, n in enumerate(SENSOR_MESSAGES) if n in self.streams)
        values: dict[str, float] = {
            Signal.integ_page: page,
            Signal.integ_active: int(active and self.condition != IntegCondition.none),
            Signal.integ_condition: int(self.condition),
            Signal.integ_streams: mask,
        }
        bad = counts.get(IntegCondition.bad_timestamp.name, 0)
        if page == 0:
            values[Signal.integ_gaps] = sum(counts.get(k, 0) for k in GAP_KINDS) + status.bus_gaps
            values[Signal.integ_samples_lost] = status.samples_lost + status.gap_samples
        elif page == 1:
            values[Signal.integ_duplicates] = max(status.frames_dropped - bad, 0)  # copies
            values[Signal.integ_bad_timestamps] = bad
            values[Signal.integ_segments] = status.segments
        else:
            values[Signal.integ_counter_jumps] = counts.get(IntegCondition.counter_jump.name, 0)
            values[Signal.integ_time_jumps] = counts.get(IntegCondition.time_jump.name, 0)
            values[Signal.integ_sensors_lost] = self.sensors_lost
        assert self.message is not None
        for sig in self.message.signals:
            if sig.name in values:
                values[sig.name] = _clamped(sig, values[sig.name])
        return values

    def frame(self, status: DiagnosisStatus, active: bool) -> OutFrame:
        """The next GW_Integrity frame: the next page, the rolling counter going on."""
        assert self.message is not None
        values = self.values(status, active, self._page)
        values[Signal.integ_counter] = self._counter
        self._counter = (self._counter + 1) % 16
        self._page = (self._page + 1) % INTEGRITY_PAGES
        data = self.message.encode(values, strict=False)
        return OutFrame(self.message.frame_id, data, BusMessage.GW_INTEGRITY)
