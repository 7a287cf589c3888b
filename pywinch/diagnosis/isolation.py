"""Fault isolation: fired residuals matched against the fault signature matrix.

The fault signature matrix (FSM) says which residual each fault can move (rows residuals,
columns faults f1..f15). Once residuals have fired, a fault is a candidate if every fired
residual is sensitive to it (no exoneration: a residual that has not fired yet does not
clear a fault, since residuals respond with different delays and magnitudes). The
structure prefers none of them (``structural_isolation``); the quantitative ranking
(ranking.py) keeps those that explain the residual vector and rejects the others at a
stated level, and is the live isolation once it has evidence. The outcome is ``isolated``
(one candidate left), ``fault_group`` (several), or ``unexplained`` (no single fault
explains the fired set: several faults at once, or something outside the fault model).
The binary rule that named the candidates whose whole signature has fired first
(``isolate_structural``) is kept for ``--coverage`` only: it turns an honest group into a
wrong single answer when the true fault's other residuals are merely slower.

The bearing features (features.py) then speak where the structure cannot: a candidate
defect, unbalance or probe bias of a bearing that the features *reject* (its time
signature contradicts the residual pair's) is removed from the set (``refine``); the
ranked (or structural) candidates stay the base, so a rejection that later windows no longer support
gives the fault back. Features never add a candidate.

``IsolationStage`` is the pipeline's isolation stage: detection events (detection.py) in,
isolation events out.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field, replace
from typing import Any

from pywinch.contract import AlarmIsolation
from pywinch.diagnosis.detection import DetectionEvent
from pywinch.diagnosis.estimation import Estimate
from pywinch.diagnosis.ranking import Ranking

# The quantitative ranking the stage asks: (structural candidates, first detection, now)
# → the ranking on the evidence since the change up to now and the size estimate of each
# ranked candidate (so that a leader the bearing features reject hands over to the next
# one with its size); None without evidence.
Ranker = Callable[[tuple[str, ...], float, float], tuple[Ranking, Mapping[str, Estimate]] | None]

__all__ = [
    "Isolation",
    "IsolationEvent",
    "IsolationStage",
    "Ranker",
    "isolate_structural",
    "ranked_isolation",
    "structural_candidates",
    "structural_isolation",
]

# The outcome codes and names are the DBC's alarm_isolation table (pywinch.contract).
NO_FAULT = int(AlarmIsolation.no_fault)
ISOLATED = int(AlarmIsolation.isolated)
FAULT_GROUP = int(AlarmIsolation.fault_group)
UNEXPLAINED = int(AlarmIsolation.unexplained)
SENSOR_LOST = int(AlarmIsolation.sensor_lost)
OUTCOMES = tuple(m.name for m in sorted(AlarmIsolation))


def _finite(x: float) -> float | None:
    """``x``, or None where it is not a number (JSON has no NaN)."""
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class Isolation:
    """Result of isolation: outcome code (DBC alarm_isolation) and candidate faults."""

    outcome: int
    candidates: tuple[str, ...]
    complete: tuple[str, ...]  # candidates whose every sensitive residual has fired
    # from the quantitative ranking (None without one); not part of the isolation's
    # identity: a new estimate alone is no new isolation
    leading: str | None = field(default=None, compare=False)
    confidence: float | None = field(default=None, compare=False)  # the leading's
    estimate: Estimate | None = field(default=None, compare=False)  # the leading's size

    def ranking_record(self) -> dict[str, Any]:
        """The ranking's part of a JSON alarm record: ``leading``, ``confidence`` and
        ``estimate`` {value, sigma2 (two sigma), unit, trend (per minute; None: not
        known)} or None."""
        est = self.estimate
        estimate: dict[str, Any] | None = None
        if est is not None and est.estimated and math.isfinite(est.value):
            estimate = {
                "fault": est.fault,
                "quantity": est.quantity,
                "value": est.value,
                "sigma2": est.two_sigma,
                "unit": est.unit,
                "trend": _finite(est.trend_per_min),
                "trend_sigma2": _finite(est.trend_two_sigma),
                "absolute": est.absolute,
                "absolute_unit": est.absolute_unit if est.absolute is not None else None,
            }
        return {"leading": self.leading, "confidence": self.confidence, "estimate": estimate}

    def ranking_text(self) -> str:
        """The ranking for the timeline ("" without one), e.g. ``leading f1 (p 0.99),
        f1: ΔR_s 10.4 ± 0.1 Ω (now 15.6 Ω)``."""
        if self.leading is None:
            return ""
        s = f"leading {self.leading} (p {self.confidence:.2f})"
        if self.estimate is not None and self.estimate.estimated:
            s += f", {self.estimate.text()}"
        return s

    @property
    def outcome_name(self) -> str:
        """The DBC's name of the outcome."""
        return OUTCOMES[self.outcome]

    def mask(self, faults: tuple[str, ...]) -> int:
        """Candidates as the DBC's bitmask (bit k−1 = fk)."""
        return sum(1 << (int(f[1:]) - 1) for f in self.candidates if f in faults)


def isolate_structural(
    fired: AbstractSet[str], signatures: Mapping[str, frozenset[str]], faults: tuple[str, ...]
) -> Isolation:
    """The binary rule (what ``--coverage`` reports as the structure's isolability): the
    structural candidates, those whose whole signature has fired named first. Not the live
    isolation: preferring a complete signature turns an honest group into a wrong single
    answer when the true fault's other residuals are merely slower or less sensitive."""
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


def structural_isolation(
    fired: AbstractSet[str], signatures: Mapping[str, frozenset[str]], faults: tuple[str, ...]
) -> Isolation:
    """The isolation the structure alone supports: every structurally consistent fault
    (one: isolated; several: their group; none: unexplained), no preference among them."""
    if not fired:
        return Isolation(NO_FAULT, (), ())
    candidates = structural_candidates(fired, signatures, faults)
    complete = tuple(
        f for f in candidates if all(r in fired for r, s in signatures.items() if f in s)
    )
    if not candidates:
        return Isolation(UNEXPLAINED, (), ())
    return Isolation(ISOLATED if len(candidates) == 1 else FAULT_GROUP, candidates, complete)


def ranked_isolation(
    ranking: Ranking, faults: tuple[str, ...], estimate: Estimate | None = None
) -> Isolation:
    """The ranking's survivors as an isolation (candidates in fault order), with the
    leading candidate, its confidence and its size ``estimate``."""
    kept = tuple(f for f in faults if f in ranking.ranked)
    lead = ranking.leading
    conf = ranking.confidence.get(lead) if lead is not None else None
    return Isolation(ISOLATED if len(kept) == 1 else FAULT_GROUP, kept, (), lead, conf, estimate)


def without(
    base: Isolation,
    rejected: AbstractSet[str],
    ranking: Ranking | None = None,
    estimates: Mapping[str, Estimate] | None = None,
) -> Isolation:
    """``base`` with the ``rejected`` candidates removed (none left: unexplained).

    With the ``ranking`` ``base`` came from, the leader is the best-ranked candidate left
    (the next one when the features reject the ranking's leader), its confidence the AIC
    weight renormalised over the candidates left, its size from ``estimates`` (the
    ranker's, or the features' for a race defect)."""
    if base.outcome not in (ISOLATED, FAULT_GROUP) or not rejected & set(base.candidates):
        return base
    kept = tuple(f for f in base.candidates if f not in rejected)
    complete = tuple(f for f in base.complete if f not in rejected)
    if not kept:
        return Isolation(UNEXPLAINED, (), ())
    out = replace(
        base,
        outcome=ISOLATED if len(kept) == 1 else FAULT_GROUP,
        candidates=kept,
        complete=complete,
    )
    if base.leading is None:
        return out
    ranked = [f for f in ranking.ranked if f in kept] if ranking is not None else []
    if not ranked:  # the ranking's survivors are all gone: no leader named
        return replace(out, leading=None, confidence=None, estimate=None)
    assert ranking is not None
    lead = ranked[0]
    total = sum(ranking.confidence.get(f, 0.0) for f in ranked) or 1.0
    estimate = (estimates or {}).get(lead)
    if lead == base.leading and estimate is None:
        estimate = base.estimate
    return replace(
        out, leading=lead, confidence=ranking.confidence.get(lead, 0.0) / total, estimate=estimate
    )


@dataclass(frozen=True)
class IsolationEvent:
    """The isolation changed: after a detection (``detection``), at its time, or when the
    bearing features rejected candidates (``rejected``: fault → the reason)."""

    time: float
    isolation: Isolation
    fired: frozenset[str]  # the residuals fired since the last acknowledge
    detection: DetectionEvent | None = None
    rejected: Mapping[str, str] | None = None
    ranking: Ranking | None = None  # the quantitative ranking the isolation came from


class IsolationStage:
    """Detection events in (``update``), the isolation they lead to out.

    ``base`` is the isolation of the residuals fired since the last acknowledge before the
    bearing features: the quantitative ranking's survivors when the ranking has evidence
    (``ranker``), otherwise every structurally consistent fault. ``current`` is ``base``
    without the candidates the features reject. ``rerank`` asks the ranking again (at the
    pipeline's batch boundaries).
    """

    def __init__(
        self,
        signatures: Mapping[str, frozenset[str]],
        faults: tuple[str, ...],
        ranker: Ranker | None = None,
    ) -> None:
        """``signatures``: the fault signature matrix, residual → the faults it is
        sensitive to; ``faults``: every fault in the model, in order; ``ranker``: the
        quantitative ranking (None: the structure alone)."""
        self.signatures = dict(signatures)
        self.faults = faults
        self.ranker = ranker
        self.current = Isolation(NO_FAULT, (), ())
        self.base = self.current  # the isolation before the features
        self.ranking: Ranking | None = None  # the ranking ``base`` came from, if any
        self.fired: frozenset[str] = frozenset()
        self.first_detection: float | None = None  # since the last acknowledge
        self.rejected: dict[str, str] = {}
        self.estimates: dict[str, Estimate] = {}  # the latest ranking's, per candidate
        # the bearing features' sizes (race defects: no window-mean model)
        self.feature_estimates: dict[str, Estimate] = {}

    def _base(
        self, fired: frozenset[str], time: float, keep: bool = False
    ) -> tuple[Isolation, Ranking | None]:
        """The isolation of ``fired`` now: ranked when the ranking has evidence (and
        explains it), otherwise structural (``keep``: without evidence now, the base
        stays as it is)."""
        structural = structural_isolation(fired, self.signatures, self.faults)
        if (
            self.ranker is None
            or self.first_detection is None
            or structural.outcome not in (ISOLATED, FAULT_GROUP)
        ):
            return structural, None
        ranked = self.ranker(structural.candidates, self.first_detection, time)
        if ranked is None:  # no evidence (yet, or in the kept windows)
            return (self.base, self.ranking) if keep else (structural, None)
        ranking, estimates = ranked
        self.estimates = dict(estimates)
        if not ranking.ranked:  # unexplained by any single candidate: the structure's set
            return structural, ranking
        lead = ranking.leading
        sizes = {**estimates, **self.feature_estimates}
        estimate = sizes.get(lead) if lead is not None else None
        return ranked_isolation(ranking, self.faults, estimate), ranking

    def update(self, detections: Iterable[DetectionEvent]) -> list[IsolationEvent]:
        """One isolation event per detection, in order."""
        out: list[IsolationEvent] = []
        for det in detections:
            if self.first_detection is None:
                self.first_detection = det.time
            self.fired = det.fired
            self.base, self.ranking = self._base(det.fired, det.time)
            self.current = self._refined(set(self.rejected))
            out.append(IsolationEvent(det.time, self.current, det.fired, det, None, self.ranking))
        return out

    def rerank(self, time: float) -> list[IsolationEvent]:
        """The ranking on the evidence up to ``time``: an event if the isolation changes
        or a leader is first named."""
        if self.first_detection is None or self.ranker is None:
            return []
        self.base, self.ranking = self._base(self.fired, time, keep=True)
        current = self._refined(set(self.rejected))
        # an event when the isolation changes, or when the ranking first names a leader
        # (and its size) for it; the latest ranking and estimate are current either way
        named = self.current.leading is None and current.leading is not None
        changed = current != self.current or named
        self.current = current
        if not changed:
            return []
        return [IsolationEvent(time, current, self.fired, None, None, self.ranking)]

    def _refined(self, rejected: AbstractSet[str]) -> Isolation:
        """``base`` without the ``rejected`` candidates, its leader the best left."""
        return without(
            self.base, rejected, self.ranking, {**self.estimates, **self.feature_estimates}
        )

    def refine(
        self,
        time: float,
        rejected: Mapping[str, str],
        sizes: Mapping[str, Estimate] | None = None,
    ) -> list[IsolationEvent]:
        """The bearing features' rejections now (fault → reason), and their size
        estimates of the race defects (``sizes``): an event if the isolation changes."""
        self.rejected = dict(rejected)
        if sizes is not None:
            self.feature_estimates = dict(sizes)
        refined = self._refined(set(rejected))
        if refined == self.current:
            return []
        self.current = refined
        return [IsolationEvent(time, refined, self.fired, None, dict(rejected), self.ranking)]

    def acknowledge(self) -> None:
        """The fired set is cleared (GW_Ack): no fault until the next detection."""
        self.current = Isolation(NO_FAULT, (), ())
        self.base = self.current
        self.ranking = None
        self.fired = frozenset()
        self.first_detection = None
        self.rejected = {}
        self.estimates = {}
        self.feature_estimates = {}
