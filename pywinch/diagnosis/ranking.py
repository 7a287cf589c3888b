"""Quantitative isolation: which structurally possible fault explains the residual vector,
and is every alternative rejected at a stated level?

Evidence: batch means (``batch`` decision windows each) of the standardised residual
window means z = (w − μ0)/σ of every active residual since the change, and the same batch
means of the sensitivity table's regressors (:mod:`pywinch.diagnosis.sensitivity`). For a
candidate f with parameter θ (its own unit) the table predicts, per batch b and residual r,

    y_b,r = X_f,b,r θ + e_b,r,    θ(t) = θ0 + θ1 (t − t̄)   (steps and drifts)        (2)

with noise covariance, per residual, diag_b(v_r + (ε_w ŷ)²) + Q_r 1 1ᵀ (the quantisation
deadband q as a constant nuisance, Q_r = q²/3σ², fully correlated over time) plus
ε² ŷ ŷᵀ (the table's own error, fully correlated). Model error scales with the
prediction: without it, responses of hundreds of σ reject their own true fault. The
white part v_r is the variance of a batch mean of z, 1/B for independent windows, and
measured per residual on the healthy windows before the first detection (PRE s, at least
MIN_BATCHES batches, never below 1/B):                                                  (4)
at hold the gear residuals' batch means vary 4× more than 1/B (the payload swinging on
the wire), and a candidate whose regressor follows that swing (the gear's mesh force)
otherwise wins on it.

Tests, each at a stated level:

1. *absolute*: reject f if its GLS residual sum RSS_f exceeds the χ²_{n−k}(1 − α) quantile,
   α = 10⁻³ (the fault cannot explain the data);
2. *relative*: reject f if AIC_f − min AIC > 2 ln ``ratio`` (the data are ``ratio`` times
   less likely under f than under the best candidate), AIC = RSS + 2k, **and** the two
   fits' responses are told apart beyond the table's accuracy,

       S = dᵀ C_s⁻¹ d > 2 ln ``ratio``,  d = ŷ_f − ŷ_best,                       (3)
       C_s = diag(1/B + (ε_s max |ŷ|)²) + Q_r 1 1ᵀ per residual,  ε_s = 0.1

   A wrong candidate whose best fit predicts the same residual vectors as the true one
   to within 10 %, up to constants within the residuals' deadbands (a drum-encoder bias
   and a gear-stiffness loss while the winch holds a steady load: both a constant offset
   of r12 and r30, the encoder bias 0.3σ more on r33), differs from it only by how it
   follows small changes of the operating point, which the healthy model error does too:
   without (3), 16 s of such evidence named the gear (ΔAIC 38) for an encoder bias.

3. *amplitude*: reject f if, on a residual of its entries, its fit's mean response over
   the evidence misses the data's mean by more than the table's accuracy (eq. 5,
   :func:`_mean_agrees`): the shape may not be bought with the mean.

Outcome: one survivor → ``isolated``; several → ``fault_group``, ranked by
Δ_f = min(ΔAIC_f, S_f) with confidences p_f = e^{−Δ_f/2} / Σ; none → ``unexplained``
with the two closest named.
Sign-constrained faults (a loss, a friction increase) fitted with the wrong sign are
fitted at θ = 0. Race defects (model ``feature``) have no window-mean model: they stay
candidates while every residual outside their bearing's pair is consistent with zero, and
are ranked level with the best, after the modelled candidates of the same AIC (they never
lead on the window means; their own evidence is the bearing features). A candidate is
excluded only by one of these tests: a residual that is slower or less sensitive never
excludes anything, because its prediction is quantitative.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from statistics import NormalDist

import numpy as np
import numpy.typing as npt

from pywinch.contract import AlarmIsolation
from pywinch.diagnosis.design import Calibration
from pywinch.diagnosis.model import WinchModel
from pywinch.diagnosis.sensitivity import (
    FaultSensitivity,
    RegressorBank,
    SensitivityTable,
    secant_regressors,
)

__all__ = [
    "ALPHA",
    "RATIO",
    "RATIO_LIVE",
    "CandidateFit",
    "Evidence",
    "Ranking",
    "RankingStage",
    "batch_variance",
    "evidence",
    "rank",
    "separation",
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
# Relative accuracy below which two candidates' predicted responses are not told apart
# (the relative test's second condition, eq. 3): the table's held-out errors are ≤ 2.6 %
# per entry, and the healthy model error that follows the operating point (torque,
# speed) is of the same order; 10 % keeps a margin over both.
SEPARATION_EPS = 0.1
# The least relative accuracy the amplitude test (eq. 5) grants a table entry's mean
# response (twice the entry's held-out tolerance where that is larger).
MEAN_TOLERANCE = 0.3
Z_MEAN = NormalDist().inv_cdf(1.0 - ALPHA / 2.0)  # the amplitude test's two-sided quantile
BATCH = 5  # windows per batch
MIN_NOISE_BATCHES = 8  # batches needed to estimate a residual's noise from the data
SECANT_ITERATIONS = 3  # fixed-point steps of a probe bias's secant response
# The sensitivity table certifies that a fault at its full size moves no residual outside
# its entries by more than this [σ] (tools/make_sensitivity.py, OUTSIDE_LIMIT): f1 at hold
# moves the bearing residuals by up to 1.4 σ through the changed current loop. Unmodelled,
# such a response rejects its own true fault once the evidence is long (R_s at 15.6 Ω held
# for 10 s: RSS 218 on 88 degrees of freedom in the last 2.4 s alone).
OUTSIDE = 1.5
MIN_BATCHES = 8  # healthy batches needed to measure a residual's batch variance
PRE = 20.0  # seconds of windows before the first detection that measure it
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
    # (M,) the variance of a batch mean per residual: 1/batch (the calibrated noise), or
    # what the data show where larger (:func:`batch_noise`)
    noise: FloatArray | None = None
    # (M,) the healthy variance of a batch mean per residual, measured before the change
    # (:func:`batch_variance`, eq. 4; never below 1/batch): None where not measured
    healthy: FloatArray | None = None

    def white(self, outside: npt.NDArray[np.bool_], allowed: float = 0.0) -> FloatArray:
        """(nb, M) the batch-mean noise variances for a candidate: the healthy variance
        (1/batch, or what the windows before the change showed where larger) on the
        residuals it models; on those ``outside``, the data's where larger, by at most
        ``allowed`` (the variance the candidate may add there)."""
        nb, m = self.z.shape
        base = np.full(m, 1.0 / self.batch) if self.healthy is None else self.healthy.copy()
        if self.noise is not None and allowed > 0.0:
            base = np.where(outside, np.maximum(base, np.minimum(self.noise, base + allowed)), base)
        return np.broadcast_to(base, (nb, m)).copy()

    def healthy_white(self) -> FloatArray:
        """(nb, M) the healthy batch-mean variances (no candidate's allowance)."""
        return self.white(np.zeros(self.z.shape[1], dtype=bool))


def batch_noise(z: FloatArray, batch: int) -> FloatArray:
    """Per residual, the variance of a batch mean: the calibration's 1/batch, or the
    data's where larger. A fault can raise the noise of a residual outside its table
    entries without moving its mean (R_s tripled at hold makes the mesh residuals r12/r30
    batch means 3x noisier), which the mean model (eq. 2) does not describe and would
    count as misfit against the true fault. Estimated from successive differences by
    their median (σ̂ = 1.4826 · median|Δz| / √2), so that steps and drifts of the mean do
    not count; used only on the residuals outside a candidate's entries (on its own
    residuals the modelled variation would pass for noise), and there by no more than
    the table's bound on what the candidate does to them (``OUTSIDE`` σ at full size):
    a candidate of size zero explains no one's noise."""
    floor = np.full(z.shape[1], 1.0 / batch)
    if len(z) < MIN_NOISE_BATCHES:
        return floor
    sd = 1.4826 * np.median(np.abs(np.diff(z, axis=0)), axis=0) / math.sqrt(2.0)
    out: FloatArray = np.maximum(floor, sd * sd)
    return out


def evidence(
    time: Series,
    raw: Mapping[str, Series],
    regressors: Mapping[tuple[str, str], Series],
    calibration: Calibration,
    batch: int = BATCH,
    white: Mapping[str, float] | None = None,
) -> Evidence | None:
    """Evidence from per-window results: window end times, raw window means per residual
    (NaN where the residual did not decide) and per-window regressor means. Windows where
    any residual is missing are dropped; None if not one whole batch remains. ``white``:
    per residual the variance of a batch mean of z (default 1/batch)."""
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
    healthy = None
    if white is not None:
        healthy = np.array([max(float(white.get(r, 0.0)), 1.0 / batch) for r in names])
    return Evidence(names, tb, zb, rb, batch, batch_noise(zb, batch), healthy)


def batch_variance(
    raw: Mapping[str, Series], calibration: Calibration, batch: int = BATCH
) -> dict[str, float]:
    """Per residual, the variance of the batch means of z over healthy windows (consecutive
    batches of ``batch`` windows; NaN windows skipped), where at least MIN_BATCHES whole
    batches exist. Independent windows give 1/batch; a residual whose healthy error varies
    slowly at this operating point (the gear residuals while the payload swings on the
    wire) gives more, and a candidate whose regressor happens to follow that variation
    must not be preferred for it."""
    out: dict[str, float] = {}
    cal = calibration.residuals
    for r, v in raw.items():
        z = (np.asarray(v, dtype=np.float64) - cal[r].mean) / cal[r].sigma
        z = z[np.isfinite(z)]
        n = len(z) // batch
        if n < MIN_BATCHES:
            continue
        zb = z[len(z) - n * batch :].reshape(n, batch).mean(axis=1)
        out[r] = float(np.var(zb, ddof=1))
    return out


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
    # the fitted response ŷ = X θ (nb·M, σ units; None for a race defect's fit)
    prediction: FloatArray | None = field(default=None, compare=False, repr=False)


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


def _regressor(ev: Evidence, residual: str, name: str, at: FloatArray | None) -> FloatArray:
    """A regressor's batch means; one with secants (a bearing stiffness) is the secant at
    the bias ``at`` of each batch (None: the tangent), interpolated on the grid."""
    secants = secant_regressors(name)
    if at is None or not secants:
        return ev.regressors[(residual, name)]
    grid = np.array([g for g, _ in secants])
    rows = np.stack([ev.regressors[(residual, n)] for _, n in secants])
    g = np.clip(at, grid[0], grid[-1])
    j = np.clip(np.searchsorted(grid, g), 1, len(grid) - 1)
    w = (g - grid[j - 1]) / (grid[j] - grid[j - 1])
    cols = np.arange(rows.shape[1])
    out: FloatArray = rows[j - 1, cols] * (1.0 - w) + rows[j, cols] * w
    return out


def _columns(
    fs: FaultSensitivity, ev: Evidence, sigma: Mapping[str, float], at: FloatArray | None = None
) -> list[FloatArray]:
    """The candidate's response per unit parameter, (nb·M) columns of σ units (``at``:
    the parameter per batch, where the response is not linear in it)."""
    nb, m = ev.z.shape
    idx = {r: k for k, r in enumerate(ev.residuals)}

    def pred(residual: str, regs: Sequence[str], coef: Sequence[float]) -> FloatArray:
        return (
            sum(
                (c * _regressor(ev, residual, p, at) for c, p in zip(coef, regs, strict=True)),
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
    try:
        cov: FloatArray = np.linalg.inv(a + reg)
    except np.linalg.LinAlgError:  # regressors that vanish together (seen once, reordered
        cov = np.asarray(np.linalg.pinv(a), dtype=np.float64)  # frames): least-norm fit
    theta: FloatArray = cov @ (x.T @ ciy).ravel()
    e = y - x @ theta
    rss = float(e @ (ciy.ravel() - cix @ theta))
    return theta, rss, cov


def _chi2_quantile(dof: int) -> float:
    """The (1 − ALPHA) quantile of χ² with ``dof`` degrees of freedom. scipy.stats is
    imported here, when an alarm is ranked, not at start-up (it costs 1.2 s of imports)."""
    from scipy import stats

    return float(stats.chi2.ppf(1.0 - ALPHA, dof))


def _largest_size(theta: FloatArray, n: int, t_rel: FloatArray) -> float:
    """The largest |θ(t)| over the evidence (|(a, b)| for a two-parameter fault)."""
    now = theta[:n, None] + (theta[n : 2 * n, None] * t_rel[None, :] if len(theta) > n else 0.0)
    return float(np.max(np.sqrt((now * now).sum(axis=0))))


def _fit(
    fault: str, fs: FaultSensitivity, ev: Evidence, sigma: Mapping[str, float], q: FloatArray
) -> CandidateFit | None:
    nb, m = ev.z.shape
    y = ev.z.ravel()
    entries = {e.residual for e in fs.entries}
    outside = np.array([r not in entries for r in ev.residuals])
    white = ev.white(outside)  # the healthy noise, until there is a size
    cols = _columns(fs, ev, sigma)
    if not cols:
        return None
    t_rel = ev.time - ev.time.mean()
    tt = np.repeat(t_rel[:, None], m, axis=1).ravel()
    n_par = 2 if fs.model == "phase" else 1

    def solve(cols: list[FloatArray]) -> tuple[FloatArray, FloatArray, float, FloatArray]:
        x = np.column_stack(cols + ([c * tt for c in cols] if nb > 1 else []))
        theta, rss, cov = _gls(y, x, nb, m, white, q, None)
        for _ in range(2):  # model error scales with the prediction
            pred = x @ theta
            # the residuals outside the entries: the table's bound on their response
            # (constant over the evidence, as the fault's size) is a nuisance, and their
            # noise may be the data's up to that bound
            size = _largest_size(theta, n_par, t_rel) / fs.full
            bound = (OUTSIDE * size) ** 2
            dvar = ev.white(outside, bound) + (EPS_W * pred.reshape(nb, m)) ** 2
            q_f = q + outside * bound
            theta, rss, cov = _gls(y, x, nb, m, dvar, q_f, EPS * pred)
        return x, theta, rss, cov

    x, theta, rss, cov = solve(cols)
    if fs.model == "linear" and any(secant_regressors(p) for e in fs.entries for p in e.regressors):
        # a probe bias: the response is the secant at the bias itself (fixed point)
        for _ in range(SECANT_ITERATIONS):
            at = theta[0] + (theta[1] * t_rel if len(theta) > 1 else 0.0)
            x, theta, rss, cov = solve(_columns(fs, ev, sigma, np.asarray(at, dtype=np.float64)))
    k = x.shape[1]
    if fs.sign > 0 and fs.model == "linear" and theta[0] < 0:  # physics: θ ≥ 0
        _, rss, _ = _gls(y, np.zeros((len(y), 0)), nb, m, white, q, None)
        theta, cov, k = np.zeros(x.shape[1]), np.zeros((x.shape[1], x.shape[1])), 0
    dof = max(len(y) - k, 1)
    pred = x @ theta
    ok = rss <= _chi2_quantile(dof) and _mean_agrees(fs, ev, pred, white, q)
    return CandidateFit(fault, rss, dof, k, theta, cov, ok, rss + 2 * k, pred)


def _mean_agrees(
    fs: FaultSensitivity, ev: Evidence, pred: FloatArray, white: FloatArray, q: FloatArray
) -> bool:
    """The amplitude test (eq. 5): on each residual of the fault's entries, the fit's mean
    response over the evidence matches the data's mean within the table's accuracy,
    |mean ŷ_r − mean z_r| ≤ max(2 tol_r, MEAN_TOLERANCE) |mean ŷ_r| + q_r
    + z_{1−α/2} √(mean v_r / nb). The GLS may trade the mean for the shape (its model
    error along the prediction is a soft nuisance): a gear-stiffness loss fitted to an
    encoder bias ramped at hold followed the shape and missed the mean offset by 42 %."""
    nb, m = ev.z.shape
    p = pred.reshape(nb, m)
    idx = {r: j for j, r in enumerate(ev.residuals)}
    for e in fs.entries:
        j = idx.get(e.residual)
        if j is None:
            continue
        mp, md = float(p[:, j].mean()), float(ev.z[:, j].mean())
        allow = max(2.0 * e.tolerance, MEAN_TOLERANCE) * abs(mp) + math.sqrt(3.0 * q[j])
        allow += Z_MEAN * math.sqrt(float(white[:, j].mean()) / nb)
        if abs(mp - md) > allow:
            return False
    return True


def separation(a: CandidateFit, b: CandidateFit, ev: Evidence, q: FloatArray) -> float:
    """How far apart two candidates' fitted responses are, measured against the table's
    accuracy and the residuals' own offsets: S = dᵀ C_s⁻¹ d with d = ŷ_a − ŷ_b and
    C_s = diag(v_r + (ε_s max(|ŷ_a|, |ŷ_b|))²) + Q_r 1 1ᵀ per residual (σ units, eq. 3;
    v_r the healthy batch-mean variance).
    Two faults whose best fits predict the same residual vectors to within the table's
    relative accuracy, or differ only by a constant within a residual's deadband (the
    offsets a healthy residual shows at an operating point), are not told apart by the
    table, however many batches agree."""
    if a.prediction is None or b.prediction is None:
        return math.inf
    nb, m = ev.z.shape
    d = a.prediction - b.prediction
    scale = np.maximum(np.abs(a.prediction), np.abs(b.prediction)).reshape(nb, m)
    dvar = ev.healthy_white() + (SEPARATION_EPS * scale) ** 2
    return float(d @ _apply_c0(d[:, None], nb, m, dvar, q).ravel())


def _defect_fit(fault: str, ev: Evidence, q: FloatArray) -> CandidateFit:
    """A race defect: any response of its bearing's pair; the rest must be zero."""
    nb = len(ev.z)
    keep = [k for k, r in enumerate(ev.residuals) if r not in DEFECT_PAIRS[fault]]
    z = ev.z[:, keep]
    white = ev.white(np.ones(len(ev.residuals), dtype=bool))[:, keep]  # healthy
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
    if not ranked_pool:
        # No quantitative candidate explains the data: a race defect (no window-mean
        # model) left alone survives by default, not by evidence, and is no isolation
        # (an unbalance ramped to its full size at hold came out "isolated f5"); the
        # structure and the bearing features decide.
        closest = sorted(fits, key=lambda f: fits[f].rss / fits[f].dof)[:2]
        return Ranking(UNEXPLAINED, (), {}, fits, tuple(closest))
    best = min((fits[f].aic for f in ranked_pool if math.isfinite(fits[f].aic)), default=0.0)
    aic = {f: (best if not math.isfinite(fits[f].aic) else fits[f].aic) for f in ok}
    limit = 2 * math.log(ratio)
    lead = min(ranked_pool, key=lambda f: aic[f])
    # The evidence against f relative to the best: its ΔAIC, but never more than the
    # table can tell the two apart (eq. 3): the test and the confidences use the same.
    delta = {
        f: (
            min(aic[f] - best, separation(fits[lead], fits[f], ev, q))
            if f != lead and aic[f] > best
            else max(aic[f] - best, 0.0)
        )
        for f in ok
    }
    # a race defect, ranked level with the best for want of a window-mean model, never
    # leads ahead of a candidate whose model explains the evidence as well (its own
    # evidence is the bearing features, which may leave it alone in the set)
    keep = sorted(
        (f for f in ok if delta[f] <= limit),
        key=lambda f: (delta[f], aic[f], table.faults[f].model == "feature"),
    )
    w = {f: math.exp(-0.5 * delta[f]) for f in keep}
    total = sum(w.values()) or 1.0
    outcome = ISOLATED if len(keep) == 1 else FAULT_GROUP
    return Ranking(outcome, tuple(keep), {f: w[f] / total for f in keep}, fits)


# Evidence starts this long after the first detection: the filters' responses to the
# fault's onset (a step the table's steady regressors do not model) have settled.
SETTLE = 0.2
KEEP = 30.0  # seconds of window results and regressors kept for the evidence
MIN_SPAN = 2.0  # the shortest latest part of the evidence the ranking falls back to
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

    def evidence(
        self, since: float, until: float, healthy_until: float | None = None
    ) -> Evidence | None:
        """Evidence from the kept windows with since < time <= until (None: too few); the
        batch variance of each residual is measured on the windows of the PRE s up to
        ``healthy_until`` (default ``since`` − SETTLE: the first detection), where enough
        of them are kept."""
        before = since - SETTLE if healthy_until is None else healthy_until
        pre = [w for w in self._kept if before - PRE < w[0] <= before]
        white = batch_variance(
            {r: np.array([w[1].get(r, math.nan) for w in pre]) for r in self.residuals},
            self.calibration,
            self.batch,
        )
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
        return evidence([w[0] for w in rows], raw, regs, self.calibration, self.batch, white)

    def rank(
        self, candidates: Sequence[str], since: float, until: float
    ) -> tuple[Ranking, Evidence] | None:
        """``candidates`` ranked on the evidence of (since, until], and that evidence
        (None: no evidence)."""
        ev = self.evidence(since, until)
        if ev is None:
            return None
        ranking = rank(ev, self.table, self.calibration, candidates, self.ratio)
        # θ(t) is a line over the evidence: a course that changed (a ramp that stopped)
        # leaves every candidate unexplained on all of it. The evidence since the change
        # of course is then the latest part: halves of it, down to MIN_SPAN s.
        span = 0.5 * (until - since)
        while not ranking.ranked and span >= MIN_SPAN:
            recent = self.evidence(until - span, until, since - SETTLE)
            if recent is None:
                break
            again = rank(recent, self.table, self.calibration, candidates, self.ratio)
            if again.ranked:
                return again, recent
            span *= 0.5
        return ranking, ev
