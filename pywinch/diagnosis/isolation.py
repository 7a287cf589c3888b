"""Fault isolation: fired residuals matched against the fault signature matrix.

The fault signature matrix (FSM) says which residual each fault can move (rows residuals,
columns faults f1..f15). Once residuals have fired, a fault is a candidate if every fired
residual is sensitive to it (no exoneration: a residual that has not fired yet does not
clear a fault, since residuals respond with different delays and magnitudes). Among the
candidates, those whose whole signature has fired are named first: a candidate that needs
further residuals to fire explains the fired set less well. The outcome is ``isolated``
(one such fault), ``fault_group`` (several the structure cannot tell apart with what has
fired), or ``unexplained`` (no single fault explains the fired set: several faults at
once, or something outside the fault model).

The bearing features (features.py) then speak where the structure cannot: a candidate
defect, unbalance or probe bias of a bearing that the features *reject* (its time
signature contradicts the residual pair's) is removed from the set (``refine``); the
structural candidates stay the base, so a rejection that later windows no longer support
gives the fault back. Features never add a candidate.

``IsolationStage`` is the pipeline's isolation stage: detection events (detection.py) in,
isolation events out.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from collections.abc import Set as AbstractSet
from dataclasses import dataclass

from pywinch.contract import AlarmIsolation
from pywinch.diagnosis.detection import DetectionEvent

__all__ = [
    "Isolation",
    "IsolationEvent",
    "IsolationStage",
    "isolate",
    "isolate_structural",
    "structural_candidates",
]

# The outcome codes and names are the DBC's alarm_isolation table (pywinch.contract).
NO_FAULT = int(AlarmIsolation.no_fault)
ISOLATED = int(AlarmIsolation.isolated)
FAULT_GROUP = int(AlarmIsolation.fault_group)
UNEXPLAINED = int(AlarmIsolation.unexplained)
SENSOR_LOST = int(AlarmIsolation.sensor_lost)
OUTCOMES = tuple(m.name for m in sorted(AlarmIsolation))


@dataclass(frozen=True)
class Isolation:
    """Result of isolation: outcome code (DBC alarm_isolation) and candidate faults."""

    outcome: int
    candidates: tuple[str, ...]
    complete: tuple[str, ...]  # candidates whose every sensitive residual has fired

    @property
    def outcome_name(self) -> str:
        """The DBC's name of the outcome."""
        return OUTCOMES[self.outcome]

    def mask(self, faults: tuple[str, ...]) -> int:
        """Candidates as the DBC's bitmask (bit k−1 = fk)."""
        return sum(1 << (int(f[1:]) - 1) for f in self.candidates if f in faults)


def isolate(
    fired: AbstractSet[str], signatures: Mapping[str, frozenset[str]], faults: tuple[str, ...]
) -> Isolation:
    """Candidates for the fired residuals; ``signatures`` maps a residual to its faults."""
    if not fired:
        return Isolation(NO_FAULT, (), ())
    candidates = [f for f in faults if all(f in signatures[r] for r in fired)]
    complete = tuple(
        f for f in candidates if all(r in fired for r, s in signatures.items() if f in s)
    )
    if not candidates:
        return Isolation(UNEXPLAINED, (), ())
    if len(candidates) == 1:
        return Isolation(ISOLATED, tuple(candidates), complete)
    # Candidates whose whole signature has fired explain the residuals better than those
    # that need more residuals to fire: name them (one: isolated; several: their group).
    best = complete or tuple(candidates)
    return Isolation(ISOLATED if len(best) == 1 else FAULT_GROUP, best, complete)


def structural_candidates(
    fired: AbstractSet[str], signatures: Mapping[str, frozenset[str]], faults: tuple[str, ...]
) -> tuple[str, ...]:
    """The structural prefilter: every fault to which each fired residual is sensitive (no
    exoneration by silence; no preference among them: that is the quantitative ranking's
    job, :mod:`pywinch.diagnosis.ranking`)."""
    if not fired:
        return ()
    return tuple(f for f in faults if all(f in signatures[r] for r in fired))


# The binary rule by name: what ``--coverage`` and the structural prefilter use.
isolate_structural = isolate


def without(base: Isolation, rejected: AbstractSet[str]) -> Isolation:
    """``base`` with the ``rejected`` candidates removed (none left: unexplained)."""
    if base.outcome not in (ISOLATED, FAULT_GROUP) or not rejected & set(base.candidates):
        return base
    kept = tuple(f for f in base.candidates if f not in rejected)
    complete = tuple(f for f in base.complete if f not in rejected)
    if not kept:
        return Isolation(UNEXPLAINED, (), ())
    return Isolation(ISOLATED if len(kept) == 1 else FAULT_GROUP, kept, complete)


@dataclass(frozen=True)
class IsolationEvent:
    """The isolation changed: after a detection (``detection``), at its time, or when the
    bearing features rejected candidates (``rejected``: fault → the reason)."""

    time: float
    isolation: Isolation
    fired: frozenset[str]  # the residuals fired since the last acknowledge
    detection: DetectionEvent | None = None
    rejected: Mapping[str, str] | None = None


class IsolationStage:
    """Detection events in (``update``), the isolation they lead to out.

    ``current`` is the isolation of the residuals fired since the last acknowledge.
    """

    def __init__(self, signatures: Mapping[str, frozenset[str]], faults: tuple[str, ...]) -> None:
        """``signatures``: the fault signature matrix, residual → the faults it is
        sensitive to; ``faults``: every fault in the model, in order."""
        self.signatures = dict(signatures)
        self.faults = faults
        self.current = Isolation(NO_FAULT, (), ())
        self.base = self.current  # the structural isolation, before the features
        self.fired: frozenset[str] = frozenset()
        self.first_detection: float | None = None  # since the last acknowledge
        self.rejected: dict[str, str] = {}

    def update(self, detections: Iterable[DetectionEvent]) -> list[IsolationEvent]:
        """One isolation event per detection, in order."""
        out: list[IsolationEvent] = []
        for det in detections:
            if self.first_detection is None:
                self.first_detection = det.time
            self.base = isolate(det.fired, self.signatures, self.faults)
            self.fired = det.fired
            self.current = without(self.base, set(self.rejected))
            out.append(IsolationEvent(det.time, self.current, det.fired, det))
        return out

    def refine(self, time: float, rejected: Mapping[str, str]) -> list[IsolationEvent]:
        """The bearing features' rejections now (fault → reason): an event if the
        isolation changes."""
        self.rejected = dict(rejected)
        refined = without(self.base, set(rejected))
        if refined == self.current:
            return []
        self.current = refined
        return [IsolationEvent(time, refined, self.fired, None, dict(rejected))]

    def acknowledge(self) -> None:
        """The fired set is cleared (GW_Ack): no fault until the next detection."""
        self.current = Isolation(NO_FAULT, (), ())
        self.base = self.current
        self.fired = frozenset()
        self.first_detection = None
        self.rejected = {}
