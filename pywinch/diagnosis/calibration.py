"""Calibration: CUSUM parameters from healthy recordings, for a target false-alarm rate.

For every residual the healthy window means (the features the CUSUM sees) are collected
from the recordings. Their mean μ0 is the residual's offset; their spread is the long-run
standard deviation, estimated by batch means (batches of ``batch`` consecutive windows), so
that correlation between neighbouring windows (slow sensor quantisation, profile-dependent
model error) widens σ instead of being ignored. The CUSUM looks for a change of ``delta``
standard deviations; its threshold is set, with Siegmund's approximation (cusum.py), for a
mean time between false alarms of ``mtbfa_hours`` for the whole service: the per-CUSUM
in-control run length is the target times the number of one-sided statistics (Bonferroni).
Finally the healthy data are run through the calibrated CUSUMs as a check; the largest
statistic relative to its threshold is reported.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from cantools.database.can import Database

from pywinch.dbc import load_dbc
from pywinch.diagnosis.assembly import measurement_streams
from pywinch.diagnosis.config import load_config
from pywinch.diagnosis.cusum import Cusum, threshold_for_arl
from pywinch.diagnosis.design import Calibration, DiagnosisDesign, ResidualCalibration
from pywinch.diagnosis.model import WinchModel
from pywinch.diagnosis.pipeline import Diagnoser
from pywinch.diagnosis.replay import frames_from_log
from pywinch.diagnosis.residuals import GENERATORS, ResidualBank, algebraic_signals
from pywinch.errors import UsageError
from pywinch.logs.reader import check_log_path

__all__ = [
    "CalibrationReport",
    "calibrate",
    "calibrate_logs",
    "library_design",
    "write_calibration",
]

Frames = Iterable[tuple[float, int, bytes]]


@dataclass(frozen=True)
class CalibrationReport:
    """The calibration and, per residual, its healthy check."""

    calibration: Calibration
    windows: dict[str, int]  # healthy windows used
    lag1: dict[str, float]  # lag-1 autocorrelation of the window means
    check: dict[str, float]  # max healthy CUSUM / threshold (must be < 1)

    def rows(self) -> list[dict[str, Any]]:
        """Per residual: the calibration, the smallest change it detects (beyond the
        deadband) and the check of the healthy data (``pywinch calibrate``'s table)."""
        return [
            {
                "residual": r,
                "mean": rc.mean,
                "sigma": rc.sigma,
                "deadband": rc.deadband,
                "threshold": rc.threshold,
                "min_detectable_change": rc.min_detectable_change + rc.deadband,
                "unit": rc.unit,
                "windows": self.windows[r],
                "healthy_max_cusum_ratio": self.check[r],
            }
            for r, rc in self.calibration.residuals.items()
        ]

    @property
    def crossed(self) -> list[str]:
        """The residuals whose healthy data cross the new threshold."""
        return [r for r, v in self.check.items() if v >= 1.0]


def _window_means(
    db: Database,
    design: DiagnosisDesign,
    model: WinchModel,
    window: int,
    runs: Iterable[Frames],
) -> tuple[dict[str, list[np.ndarray]], list[dict[str, np.ndarray]]]:
    """Healthy window means per residual and run, and each run's decoded measurements."""
    unit = Calibration(
        window,
        1.0,
        {r: ResidualCalibration(0.0, 1.0, 1.0, math.inf) for r in design.residuals},
    )
    out: dict[str, list[np.ndarray]] = {r: [] for r in design.residuals}
    measurements: list[dict[str, np.ndarray]] = []
    for frames in runs:
        diag = Diagnoser(db, design, unit, model, record=True, capture=True)
        diag.feed(frames)
        for r in design.residuals:
            vals = [w.raw[r] for w in diag.windows if r in w.raw]
            out[r].append(np.asarray(vals, dtype=np.float64))
        names = diag.captured[0].keys() if diag.captured else ()
        measurements.append({m: np.concatenate([b[m] for b in diag.captured]) for m in names})
    return out, measurements


def _lsb(db: Database) -> dict[str, float]:
    """Resolution (one LSB) of every measurement signal of the DBC."""
    out: dict[str, float] = {}
    for msg in db.messages:
        for sig in msg.signals:
            if not sig.name.endswith("_counter") and not sig.is_float:
                out[sig.name] = float(sig.scale)
    return out


def _residual_windows(
    residuals: list[str], model: WinchModel, meas: dict[str, np.ndarray], window: int, dt: float
) -> dict[str, np.ndarray]:
    bank = ResidualBank([GENERATORS[r] for r in residuals], model, dt)
    res = bank.compute(algebraic_signals(meas, model, dt=dt), residuals)
    n = len(next(iter(meas.values()))) // window * window
    return {r: res[r][:n].reshape(-1, window).mean(axis=1) for r in residuals}


def quantisation_deadband(
    db: Database,
    residuals: list[str],
    model: WinchModel,
    window: int,
    runs: list[dict[str, np.ndarray]],
    dt: float,
) -> dict[str, float]:
    """Per residual: the window-mean shift that static errors of half an LSB can cause.

    Each measurement in turn is offset by half its LSB (the largest error rounding can make,
    and one that does not average out while the winch stands still); the shifts of the
    window means add up per window, and the largest over all healthy runs (after the
    filters' start-up) is the deadband.
    """
    lsb = _lsb(db)
    worst = dict.fromkeys(residuals, 0.0)
    skip = 20  # windows of filter start-up
    for meas in runs:
        if not meas:
            continue
        base = _residual_windows(residuals, model, meas, window, dt)
        total = {r: np.zeros_like(base[r]) for r in residuals}
        for m in sorted(meas):
            users = [r for r in residuals if m in GENERATORS[r].measurements]
            if not users or m not in lsb:
                continue
            probe = dict(meas)
            probe[m] = meas[m] + 0.5 * lsb[m]
            shifted = _residual_windows(users, model, probe, window, dt)
            for r in users:
                total[r] += np.abs(shifted[r] - base[r])
        for r in residuals:
            if len(total[r]) > skip:
                worst[r] = max(worst[r], float(total[r][skip:].max()))
    return worst


def library_design(residuals: list[str] | None = None) -> DiagnosisDesign:
    """A design with the whole generator library (or ``residuals``), for calibration."""
    names = tuple(residuals if residuals is not None else GENERATORS)
    empty: frozenset[str] = frozenset()
    return DiagnosisDesign(names, (), dict.fromkeys(names, empty), dict.fromkeys(names, empty))


def calibrate(
    db: Database,
    design: DiagnosisDesign,
    model: WinchModel,
    runs: list[Frames],
    *,
    window: int = 50,
    delta: float = 1.0,
    mtbfa_hours: float = 8.0,
    batch: int = 20,
    dt: float = 0.001,
) -> CalibrationReport:
    """CUSUM parameters for ``design`` from healthy ``runs`` (each an iterable of frames)."""
    if not runs:
        raise ValueError("calibration needs at least one healthy recording")
    runs_list = [list(r) for r in runs]
    means, measurements = _window_means(db, design, model, window, runs_list)
    deadband = quantisation_deadband(db, list(design.residuals), model, window, measurements, dt)
    residuals: dict[str, ResidualCalibration] = {}
    counts: dict[str, int] = {}
    lag1: dict[str, float] = {}
    windows_per_hour = 3600.0 / (window * dt)
    sides = 2 * len(design.residuals)
    h_std = threshold_for_arl(mtbfa_hours * windows_per_hour * sides, delta / 2)
    for r in design.residuals:
        series = [s for s in means[r] if len(s) > 0]
        allv = np.concatenate(series) if series else np.zeros(0)
        if len(allv) < 4 * batch:
            raise ValueError(
                f"residual {r}: only {len(allv)} healthy windows; record more healthy data"
            )
        mu = float(allv.mean())
        batch_means = []
        for s in series:
            n = len(s) // batch
            if n:
                batch_means.append(s[: n * batch].reshape(n, batch).mean(axis=1))
        bm = np.concatenate(batch_means)
        sigma_lr = float(bm.std(ddof=1) * math.sqrt(batch))
        sigma = max(sigma_lr, float(allv.std(ddof=1)))
        rho = [
            float(np.corrcoef(s[:-1], s[1:])[0, 1]) for s in series if len(s) > 2 and s.std() > 0
        ]
        lag1[r] = float(np.mean(rho)) if rho else 0.0
        counts[r] = len(allv)
        residuals[r] = ResidualCalibration(
            mu, sigma, delta, delta * h_std, GENERATORS[r].unit, deadband[r]
        )
    cal = Calibration(window, mtbfa_hours, residuals)
    check: dict[str, float] = {}
    for r in design.residuals:
        worst = 0.0
        rc = residuals[r]
        for s in means[r]:
            c = Cusum(rc.delta, rc.threshold)
            for v in s.tolist():
                c.update(np.array([rc.standardise(v)]))
                worst = max(worst, c.value)
        check[r] = worst / rc.threshold
    return CalibrationReport(cal, counts, lag1, check)


def _check_dbc_measurements(db: Database, dbc: str | None) -> None:
    """Every generator of the library is calibrated: the DBC must carry every measurement
    they read (a renamed signal is named here, not a KeyError deep in a filter)."""
    name = dbc or "the shipped DBC"
    try:
        carried = set(measurement_streams(db))
    except KeyError as exc:
        raise UsageError(
            f"{name}: the DBC does not carry what the diagnosis needs: {exc}"
        ) from None
    lacking = {r: sorted(set(g.measurements) - carried) for r, g in GENERATORS.items()}
    lacking = {r: ms for r, ms in lacking.items() if ms}
    if lacking:
        missing = sorted({m for ms in lacking.values() for m in ms})
        raise UsageError(
            f"{name}: the DBC carries no signal {', '.join(missing)}, which residual(s) "
            f"{', '.join(lacking)} need; calibrate with the winch's DBC"
        )


def calibrate_logs(
    logs: Sequence[str | Path],
    *,
    dbc: str | None = None,
    config: str | None = None,
    window: int = 50,
    delta: float = 1.0,
    mtbfa_hours: float = 8.0,
) -> CalibrationReport:
    """:func:`calibrate` every generator of the library (so that any design can use the
    result) from the healthy candump/ASC/BLF ``logs``, with the DBC and the diagnosis
    config's [model] overrides; a :class:`~pywinch.errors.UsageError` names what is wrong
    (a log that is missing or has no data frames, too little healthy data)."""
    for log in logs:
        check_log_path(log)
    db = load_dbc(dbc)
    _check_dbc_measurements(db, dbc)
    model = load_config(config).model
    runs: list[Frames] = []
    for log in logs:
        try:
            frames = list(frames_from_log(log))
        except OSError as exc:
            raise UsageError(f"{log}: {exc.strerror or exc}") from None
        if not frames:
            raise UsageError(f"{log}: no CAN data frames in this log")
        runs.append(frames)
    try:
        return calibrate(
            db,
            library_design(),
            model,
            runs,
            window=window,
            delta=delta,
            mtbfa_hours=mtbfa_hours,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def write_calibration(report: CalibrationReport, comment: str = "") -> str:
    """The calibration as TOML text (what ``load_calibration`` reads)."""
    cal = report.calibration
    lines = [
        "# pywinch diagnosis calibration (pywinch calibrate).",
        *(f"# {line}" for line in comment.splitlines()),
        f"window = {cal.window}",
        f"mtbfa_hours = {cal.mtbfa_hours!r}",
        "",
    ]
    for r, rc in cal.residuals.items():
        lines += [
            f"[residuals.{r}]",
            f"mean = {rc.mean!r}",
            f"sigma = {rc.sigma!r}",
            f"delta = {rc.delta!r}",
            f"threshold = {rc.threshold!r}",
            f'unit = "{rc.unit}"',
            f"deadband = {rc.deadband!r}",
            f"# min detectable change {rc.min_detectable_change:.4g} {rc.unit}; "
            f"{report.windows[r]} healthy windows, lag-1 correlation {report.lag1[r]:.2f}, "
            f"healthy max CUSUM {report.check[r]:.2f} of threshold",
            "",
        ]
    return "\n".join(lines)
