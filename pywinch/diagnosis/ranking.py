"""Quantitative isolation: which structurally possible fault explains the residual vector,
and is every alternative rejected at a stated level?

Evidence: batch means (``batch`` decision windows each) of the standardised residual
window means z = (w − μ0)/σ of every active residual since the change, and the same batch
means of the sensitivity table's regressors (:mod:`pywinch.diagnosis.sensitivity`). For a
candidate f with parameter θ (its own unit) the table predicts, per batch b and residual r,

    y_b,r = X_f,b,r θ + e_b,r,    θ(t) = θ0 + θ1 (t − t̄)   (steps and drifts)        (2)

with noise covariance, per residual, diag_b(1/B + (ε_w ŷ)²) + Q_r 1 1ᵀ (the quantisation
deadband q as a constant nuisance, Q_r = q²/3σ², fully correlated over time) plus
ε² ŷ ŷᵀ (the table's own error, fully correlated). Model error scales with the
prediction: without it, responses of hundreds of σ reject their own true fault.

Tests, each at a stated level:

1. *absolute*: reject f if its GLS residual sum RSS_f exceeds the χ²_{n−k}(1 − α) quantile,
   α = 10⁻³ (the fault cannot explain the data);
2. *relative*: reject f if AIC_f − min AIC > 2 ln ``ratio`` (the data are ``ratio`` times
   less likely under f than under the best candidate), AIC = RSS + 2k.

Outcome: one survivor → ``isolated``; several → ``fault_group``, ranked by AIC with
confidences p_f = e^{−ΔAIC/2} / Σ; none → ``unexplained`` with the two closest named.
Sign-constrained faults (a loss, a friction increase) fitted with the wrong sign are
fitted at θ = 0. Race defects (model ``feature``) have no window-mean model: they stay
candidates while every residual outside their bearing's pair is consistent with zero, and
are ranked level with the best (their confidence comes from bearing features, a later
step). A candidate is excluded only by one of these tests: a residual that is slower or
less sensitive never excludes anything, because its prediction is quantitative.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pywinch.contract import AlarmIsolation
from pywinch.diagnosis.design import Calibration
from pywinch.diagnosis.model import WinchModel
from pywinch.diagnosis.sensitivity import FaultSensitivity, RegressorBank, SensitivityTable

__all__ = [
    "ALPHA",
    "RATIO",
    "RATIO_LIVE",
    "CandidateFit",
    "Evidence",
    "Ranking",
    "RankingStage",
    "evidence",
    "rank",
]

FloatArray = npt.NDArray[np.float64]
Series = Sequence[float] | FloatArray

# Outcome names: the DBC's alarm_isolation table.
ISOLATED = AlarmIsolation.isolated.name
FAULT_GROUP = AlarmIsolation.fault_group.name
UNEXPLAINED = AlarmIsolation.unexplained.name
ALPHA = 1e-3  # level of the absolute χ² test
RATIO = 1000.0  # likelihood ratio of the relative (AIC) test
EPS = 0.05  # relative error of a table prediction, fully correlated over the evidence
EPS_W = 0.02  # relative shape error per batch
BATCH = 5  # windows per batch
# Each bearing's residual pair (the defect candidates' only residuals).
DEFECT_PAIRS = {"f5": ("r20", "r21"), "f14": ("r38", "r39")}


@dataclass(frozen=True)
class Evidence:
    """Batch means of z per active residual and of the table's regressors."""

    residuals: tuple[str, ...]
    time: FloatArray  # (nb,) batch mid times
    z: FloatArray  # (nb, M)
    regressors: Mapping[tuple[str, str], FloatArray]  # (nb,) each
    batch: int


def evidence(
    time: Series,
    raw: Mapping[str, Series],
    regressors: Mapping[tuple[str, str], Series],
    calibration: Calibration,
    batch: int = BATCH,
) -> Evidence | None:
    """Evidence from per-window results: window end times, raw window means per residual
    (NaN where the residual did not decide) and per-window regressor means. Windows where
    any residual is missing are dropped; None if not one whole batch remains."""
    names = tuple(raw)
    t = np.asarray(time, dtype=np.float64)
    cal = calibration.residuals
    z = np.column_stack(
        [(np.asarray(raw[r], dtype=np.float64) - cal[r].mean) / cal[r].sigma for r in names]
    )
    ok = np.all(np.isfinite(z), axis=1)
    n = int(ok.sum()) // batch
    if n == 0:
        return None
    idx = np.flatnonzero(ok)[: n * batch]
    zb = z[idx].reshape(n, batch, -1).mean(axis=1)
    tb = t[idx].reshape(n, batch).mean(axis=1)
    rb = {
        k: np.asarray(v, dtype=np.float64)[idx].reshape(n, batch).mean(axis=1)
        for k, v in regressors.items()
    }
    return Evidence(names, tb, zb, rb, batch)


@dataclass(frozen=True)
class CandidateFit:
    """One candidate's fit: θ = (θ0 per parameter, then θ1 per parameter), covariance."""

    fault: str
    rss: float
    dof: int
    k: int  # fitted parameters
    theta: FloatArray
    cov: FloatArray
    consistent: bool  # passed the absolute test
    aic: float


@dataclass(frozen=True)
class Ranking:
    """The quantitative isolation: outcome name, survivors by AIC with confidences."""

    outcome: str  # ISOLATED, FAULT_GROUP or UNEXPLAINED (the DBC's names)
    ranked: tuple[str, ...]  # survivors, best first
    confidence: Mapping[str, float]
    fits: Mapping[str, CandidateFit]
    closest: tuple[str, ...] = ()  # unexplained: the two best fits

    @property
    def leading(self) -> str | None:
        """The best surviving candidate (None when unexplained)."""
        return self.ranked[0] if self.ranked else None


def _columns(fs: FaultSensitivity, ev: Evidence, sigma: Mapping[str, float]) -> list[FloatArray]:
    """The candidate's response per unit parameter, (nb·M) columns of σ units."""
    nb, m = ev.z.shape
    idx = {r: k for k, r in enumerate(ev.residuals)}

    def pred(residual: str, regs: Sequence[str], coef: Sequence[float]) -> FloatArray:
        return (
            sum(
                (c * ev.regressors[(residual, p)] for c, p in zip(coef, regs, strict=True)),
                np.zeros(nb),
            )
            / sigma[residual]
        )

    if fs.model == "phase":  # a cos θ − b sin θ on x, a sin θ + b cos θ on y
        ex, ey = fs.entries
        if ex.residual not in idx or ey.residual not in idx:
            return []
        a = np.zeros((nb, m))
        b = np.zeros((nb, m))
        cos_x = pred(ex.residual, ex.regressors, ex.coef)
        sin_y = pred(ey.residual, ey.regressors, ey.coef)
        # the pair's filters are equal (same τ): the other axis's filtered regressor
        # serves for the quadrature part
        a[:, idx[ex.residual]] = cos_x
        a[:, idx[ey.residual]] = sin_y
        b[:, idx[ex.residual]] = -sin_y * ex.coef[0] / ey.coef[0]
        b[:, idx[ey.residual]] = cos_x * ey.coef[0] / ex.coef[0]
        return [a.ravel(), b.ravel()]
    col = np.zeros((nb, m))
    for e in fs.entries:
        if e.residual in idx:
            col[:, idx[e.residual]] = pred(e.residual, e.regressors, e.coef)
    return [col.ravel()]


def _apply_c0(v: FloatArray, nb: int, m: int, dvar: FloatArray, q: FloatArray) -> FloatArray:
    """C0⁻¹ v for C0 = diag(dvar) + Q_r 1 1ᵀ per residual (Sherman-Morrison per residual)."""
    w = v.reshape(nb, m, -1)
    di = (1.0 / dvar)[:, :, None]
    diw = di * w
    s = diw.sum(axis=0, keepdims=True)
    den = 1.0 + q[None, :, None] * di.sum(axis=0, keepdims=True)
    out: FloatArray = (diw - di * q[None, :, None] * s / den).reshape(nb * m, -1)
    return out


def _gls(
    y: FloatArray,
    x: FloatArray,
    nb: int,
    m: int,
    dvar: FloatArray,
    q: FloatArray,
    extra: FloatArray | None,
) -> tuple[FloatArray, float, FloatArray]:
    """GLS with C = C0 + p pᵀ (``extra`` = p): θ, RSS = eᵀC⁻¹e, (XᵀC⁻¹X)⁻¹."""
    yy = y[:, None]
    ciy = _apply_c0(yy, nb, m, dvar, q)
    cix = _apply_c0(x, nb, m, dvar, q) if x.shape[1] else np.zeros((len(y), 0))
    if extra is not None:
        p = extra[:, None]
        cip = _apply_c0(p, nb, m, dvar, q)
        den = 1.0 + float((p.T @ cip).item())
        ciy = ciy - cip * float((p.T @ ciy).item()) / den
        if x.shape[1]:
            cix = cix - cip @ (p.T @ cix) / den
    if x.shape[1] == 0:
        return np.zeros(0), float((yy.T @ ciy).item()), np.zeros((0, 0))
    a = x.T @ cix
    reg = 1e-12 * np.trace(a) / len(a) * np.eye(len(a))
    cov: FloatArray = np.linalg.inv(a + reg)
    theta: FloatArray = cov @ (x.T @ ciy).ravel()
    e = y - x @ theta
    rss = float(e @ (ciy.ravel() - cix @ theta))
    return theta, rss, cov


def _chi2_quantile(dof: int) -> float:
    """The (1 − ALPHA) quantile of χ² with ``dof`` degrees of freedom. scipy.stats is
    imported here, when an alarm is ranked, not at start-up (it costs 1.2 s of imports)."""
    from scipy import stats

    return float(stats.chi2.ppf(1.0 - ALPHA, dof))


def _fit(
    fault: str, fs: FaultSensitivity, ev: Evidence, sigma: Mapping[str, float], q: FloatArray
) -> CandidateFit | None:
    nb, m = ev.z.shape
    y = ev.z.ravel()
    white = np.full((nb, m), 1.0 / ev.batch)
    cols = _columns(fs, ev, sigma)
    if not cols:
        return None
    tt = np.repeat((ev.time - ev.time.mean())[:, None], m, axis=1).ravel()
    x = np.column_stack(cols + ([c * tt for c in cols] if nb > 1 else []))
    theta, rss, cov = _gls(y, x, nb, m, white, q, None)
    for _ in range(2):  # model error scales with the prediction
        pred = x @ theta
        dvar = white + (EPS_W * pred.reshape(nb, m)) ** 2
        theta, rss, cov = _gls(y, x, nb, m, dvar, q, EPS * pred)
    k = x.shape[1]
    if fs.sign > 0 and fs.model == "linear" and theta[0] < 0:  # physics: θ ≥ 0
        _, rss, _ = _gls(y, np.zeros((len(y), 0)), nb, m, white, q, None)
        theta, cov, k = np.zeros(x.shape[1]), np.zeros((x.shape[1], x.shape[1])), 0
    dof = max(len(y) - k, 1)
    ok = rss <= _chi2_quantile(dof)
    return CandidateFit(fault, rss, dof, k, theta, cov, ok, rss + 2 * k)


def _defect_fit(fault: str, ev: Evidence, q: FloatArray) -> CandidateFit:
    """A race defect: any response of its bearing's pair; the rest must be zero."""
    nb = len(ev.z)
    keep = [k for k, r in enumerate(ev.residuals) if r not in DEFECT_PAIRS[fault]]
    z = ev.z[:, keep]
    white = np.full(z.shape, 1.0 / ev.batch)
    _, rss, _ = _gls(z.ravel(), np.zeros((z.size, 0)), nb, len(keep), white, q[keep], None)
    dof = max(z.size, 1)
    ok = rss <= _chi2_quantile(dof)
    return CandidateFit(fault, rss, dof, 0, np.zeros(0), np.zeros((0, 0)), ok, math.inf)


def rank(
    ev: Evidence,
    table: SensitivityTable,
    calibration: Calibration,
    candidates: Sequence[str],
    ratio: float = RATIO,
) -> Ranking:
    """Rank ``candidates`` (the structurally possible ones) on the evidence."""
    cal = calibration.residuals
    sigma = {r: cal[r].sigma for r in ev.residuals}
    q = np.array([(cal[r].deadband / cal[r].sigma) ** 2 / 3.0 for r in ev.residuals])
    fits: dict[str, CandidateFit] = {}
    for f in candidates:
        fs = table.faults.get(f)
        if fs is None:
            continue
        fit = _defect_fit(f, ev, q) if fs.model == "feature" else _fit(f, fs, ev, sigma, q)
        if fit is not None:
            fits[f] = fit
    ok = [f for f, v in fits.items() if v.consistent]
    ranked_pool = [f for f in ok if fits[f].k > 0 or table.faults[f].model != "feature"]
    if not ok:
        closest = sorted(fits, key=lambda f: fits[f].rss / fits[f].dof)[:2]
        return Ranking(UNEXPLAINED, (), {}, fits, tuple(closest))
    best = min((fits[f].aic for f in ranked_pool if math.isfinite(fits[f].aic)), default=0.0)
    aic = {f: (best if not math.isfinite(fits[f].aic) else fits[f].aic) for f in ok}
    keep = sorted((f for f in ok if aic[f] - best <= 2 * math.log(ratio)), key=lambda f: aic[f])
    w = {f: math.exp(-0.5 * (aic[f] - best)) for f in keep}
    total = sum(w.values()) or 1.0
    outcome = ISOLATED if len(keep) == 1 else FAULT_GROUP
    return Ranking(outcome, tuple(keep), {f: w[f] / total for f in keep}, fits)


# Evidence starts this long after the first detection: the filters' responses to the
# fault's onset (a step the table's steady regressors do not model) have settled.
SETTLE = 0.2
KEEP = 30.0  # seconds of window results and regressors kept for the evidence
# The live ranking's likelihood ratio. Live, the ranking is asked again at every batch on
# evidence growing to KEEP s, where the table's model error (correlated over the evidence)
# accumulates: at 1000, a drum-encoder bias of a third of 20 LSB on a lower/hoist cycle
# came out "isolated f8" after 47 s (ΔAIC 17 for a model misfit). A wrong single answer is
# the worst outcome; 10⁶ (2 ln = 27.6) keeps the group there and costs f1 one batch.
RATIO_LIVE = 1e6


class RankingStage:
    """The live ranking: regressors per run of samples, window results kept, ``rank`` on
    the evidence since the change.

    ``push`` takes each run of samples' measurements (the same runs the residual stage
    gets, its filters restarted where the residuals' restart) and the decision windows the
    run completed; the window means of the residuals and of the regressors are kept in a
    ring of ``KEEP`` seconds. ``rank`` uses only windows up to a given time, so the result
    does not depend on how the samples were split into runs (live and offline agree)."""

    def __init__(
        self,
        residuals: Sequence[str],
        table: SensitivityTable,
        calibration: Calibration,
        dt: float,
        *,
        batch: int = BATCH,
        keep: float = KEEP,
        ratio: float = RATIO_LIVE,
    ) -> None:
        """``residuals``: the computed residuals; ``dt``: the sample time; ``ratio``: the
        relative test's likelihood ratio."""
        self.residuals = tuple(residuals)
        self.ratio = ratio
        self.table = table
        self.calibration = calibration
        self.batch = batch
        self.window = calibration.window
        self.pairs = [p for p in table.pairs() if p[0] in self.residuals]
        self.bank = RegressorBank(self.pairs, dt, self.window)
        n = max(batch, round(keep / (self.window * dt)))
        # (window end time, raw window means, regressor window means)
        self._kept: deque[tuple[float, Mapping[str, float], dict[tuple[str, str], float]]] = deque(
            maxlen=n
        )
        self._regs: deque[dict[tuple[str, str], float]] = deque()  # not yet paired
        self._windows: deque[tuple[float, Mapping[str, float]]] = deque()
        self.windows_seen = 0  # decision windows since the start (batch boundaries)

    def push(
        self,
        meas: Mapping[str, FloatArray],
        model: WinchModel,
        restarted: Collection[str],
        windows: Sequence[tuple[float, Mapping[str, float]]],
    ) -> list[float]:
        """One run of samples; ``windows``: (time, raw window means) of the decision
        windows it completed. Returns the times of the batch boundaries among them."""
        if restarted:
            self.bank.restart(restarted)
        regs = self.bank.push(meas, model)
        n = len(next(iter(regs.values()))) if regs else len(windows)
        for k in range(n):
            self._regs.append({p: float(v[k]) for p, v in regs.items()})
        self._windows.extend(windows)
        while self._regs and self._windows:
            t, raw = self._windows.popleft()
            self._kept.append((t, raw, self._regs.popleft()))
        boundaries = []
        for t, _ in windows:
            self.windows_seen += 1
            if self.windows_seen % self.batch == 0:
                boundaries.append(t)
        return boundaries

    def evidence(self, since: float, until: float) -> Evidence | None:
        """Evidence from the kept windows with since < time <= until (None: too few)."""
        rows = [w for w in self._kept if since < w[0] <= until]
        if len(rows) < self.batch:
            return None
        # residuals that decided in at least half the windows (one in warm-up or suspended
        # for most of them is left out, not every window with it)
        names = [r for r in self.residuals if 2 * sum(r in w[1] for w in rows) >= len(rows)]
        if not names:
            return None
        nan = math.nan
        raw = {r: np.array([w[1].get(r, nan) for w in rows]) for r in names}
        regs = {p: np.array([w[2].get(p, nan) for w in rows]) for p in self.pairs}
        return evidence([w[0] for w in rows], raw, regs, self.calibration, self.batch)

    def rank(
        self, candidates: Sequence[str], since: float, until: float
    ) -> tuple[Ranking, Evidence] | None:
        """``candidates`` ranked on the evidence of (since, until], and that evidence
        (None: no evidence)."""
        ev = self.evidence(since, until)
        if ev is None:
            return None
        return rank(ev, self.table, self.calibration, candidates, self.ratio), ev
