"""Fault size estimation: θ̂ ± 2σ in the fault's own unit, and its trend.

The estimate comes out of the isolation fit (:mod:`pywinch.diagnosis.ranking`, eq. 2):
θ(t) = θ0 + θ1 (t − t̄) fitted by GLS with the table's model error, so θ̂ at time t is
θ0 + θ1 (t − t̄) with variance from (XᵀC⁻¹X)⁻¹, and θ1 ± 2σ is the incipient-fault rate
(reported per minute). The value is reported in the unit a technician reads (the table's
``report_unit`` and ``report_scale``: biases in their sensor's unit, losses in %), and for
the parametric faults with a nominal value also as the absolute quantity (R_s in Ω, b and
μ_wh). An unbalance (two-parameter phase model) is reported as |F_u| = √(a² + b²).
Race defects (f5, f14) have no window-mean model: **not estimated** here (their size
needs the bearing features, a later step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pywinch.diagnosis.model import WinchModel
from pywinch.diagnosis.ranking import CandidateFit
from pywinch.diagnosis.sensitivity import FaultSensitivity

__all__ = ["NOMINAL", "Estimate", "estimate"]

# Faults whose θ is a change of a model parameter: the parameter (absolute value = nominal + θ).
NOMINAL = {"f1": "R_s", "f2": "b_friction", "f9": "mu_wh"}


@dataclass(frozen=True)
class Estimate:
    """A candidate's size now, in the report unit (NaN when not estimated)."""

    fault: str
    quantity: str
    unit: str
    value: float
    two_sigma: float
    trend_per_min: float  # d(value)/dt, per minute
    trend_two_sigma: float
    absolute: float | None = None  # nominal + θ for NOMINAL faults (θ's unit)
    absolute_unit: str = ""
    estimated: bool = True
    report_scale: float = 1.0  # value = θ · report_scale (θ in the table's unit)

    @property
    def theta(self) -> float:
        """The estimate θ̂ in the fault's own unit (the table's: Ω, A, rad, µm, m, …)."""
        return self.value / self.report_scale

    @property
    def theta_two_sigma(self) -> float:
        """2σ of :attr:`theta`."""
        return self.two_sigma / self.report_scale

    @property
    def theta_trend(self) -> float:
        """d(θ)/dt per minute, in the fault's own unit."""
        return self.trend_per_min / self.report_scale

    def text(self) -> str:
        """One line for the timeline, e.g. ``f1: ΔR_s 10.4 ± 0.1 Ω (R_s 15.6 Ω)``."""
        if not self.estimated:
            return f"{self.fault}: {self.quantity} not estimated"
        s = f"{self.fault}: {self.quantity} {self.value:.4g} ± {self.two_sigma:.2g} {self.unit}"
        if self.absolute is not None:
            s += f" (now {self.absolute:.4g} {self.absolute_unit})"
        if abs(self.trend_per_min) > self.trend_two_sigma:
            s += f", {'rising' if self.trend_per_min > 0 else 'falling'} "
            s += f"{abs(self.trend_per_min):.3g} {self.unit}/min"
        return s


def estimate(
    fit: CandidateFit, fs: FaultSensitivity, model: WinchModel, dt_from_mean: float
) -> Estimate:
    """The size of ``fit``'s fault ``dt_from_mean`` s after its evidence's mean time (the
    latest batch: now), from its θ0, θ1 and their covariance."""
    scale = fs.report_scale
    if fs.model == "feature" or fit.theta.size == 0:
        nan = math.nan
        unit = fs.report_unit
        return Estimate(
            fit.fault, fs.quantity, unit, nan, nan, nan, nan, estimated=False, report_scale=scale
        )
    n = 2 if fs.model == "phase" else 1
    has_trend = fit.theta.size >= 2 * n
    th0 = fit.theta[:n]
    th1 = fit.theta[n : 2 * n] if has_trend else np.zeros(n)
    now = th0 + th1 * dt_from_mean
    # d(now)/d(θ0, θ1) per parameter
    jac = np.zeros((n, fit.theta.size))
    for k in range(n):
        jac[k, k] = 1.0
        if has_trend:
            jac[k, n + k] = dt_from_mean
    cov_now = jac @ fit.cov @ jac.T
    cov_rate = fit.cov[n : 2 * n, n : 2 * n] if has_trend else np.zeros((n, n))
    if n == 2:  # |F_u| and its rate, by the gradient of the norm
        mag = float(np.hypot(*now))
        g = now / mag if mag > 0 else np.array([1.0, 0.0])
        value, var = mag, float(g @ cov_now @ g)
        rate, rate_var = float(g @ th1), float(g @ cov_rate @ g)
    else:
        value, var = float(now[0]), float(cov_now[0, 0])
        rate, rate_var = float(th1[0]), float(cov_rate[0, 0])
    absolute = None
    if fit.fault in NOMINAL:
        absolute = float(getattr(model, NOMINAL[fit.fault])) + value
    return Estimate(
        fit.fault,
        fs.quantity,
        fs.report_unit,
        value * scale,
        2.0 * math.sqrt(max(var, 0.0)) * scale,
        rate * 60.0 * scale,
        2.0 * math.sqrt(max(rate_var, 0.0)) * 60.0 * scale,
        absolute,
        fs.unit,
        report_scale=scale,
    )
