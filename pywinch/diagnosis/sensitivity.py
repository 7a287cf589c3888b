"""Fault sensitivities: how much each residual moves per unit of each fault, at any
operating point.

A residual r's healthy-relative window mean under a fault f of size θ_f (in the fault's
own unit) is, to first order,

    E[w_r,k] − μ0_r = θ_f · Σ_j c_rfj · W_k[ s^o_j F_r(s) φ_j(y) ]            (1)

with W_k the decision-window mean, F_r the residual's own state-variable filter (so a
prediction has the residual's transient), and φ_j a **regressor**: a signal computed from
the measurements that carries the operating point (a current, a speed, the mesh force,
the wire stiffness, the shaft angle, a bearing's contact stiffness). The analytic
linearisation of each relation chooses the φ's (:data:`REGRESSORS`, each with its reason);
the plant fits and certifies the coefficients c (``tools/make_sensitivity.py``, ``make
sensitivity``: paired healthy/faulted runs with the same seed on a grid of operating
conditions, a held-out seed set for ``rel_error``). One coefficient per (fault, residual,
regressor) covers every speed, payload and depth, because the regressor carries them.

The shipped table is ``pywinch/data/sensitivity.toml``; :func:`load_sensitivity` reads and
checks it. :class:`RegressorBank` computes the filtered regressor window means from
measurement blocks, the same in any block split (the residual bank's filters).
docs/diagnosis.md gives the table and its regeneration.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pywinch.diagnosis.filters import DerivativeFilter, _lfilter
from pywinch.diagnosis.model import WinchModel
from pywinch.diagnosis.residuals import GENERATORS, _bearing_forces
from pywinch.errors import Error
from pywinch.textfile import TextFileError, load_toml

__all__ = [
    "MODELS",
    "REGRESSORS",
    "SCHEMA",
    "SCHEMA_VERSION",
    "SECANT_GRID",
    "Entry",
    "FaultSensitivity",
    "Regressor",
    "RegressorBank",
    "SensitivityError",
    "SensitivityTable",
    "default_sensitivity_path",
    "load_sensitivity",
    "regressor_signals",
    "secant_name",
    "secant_regressors",
    "sensitivity_text",
    "validate_table",
]

FloatArray = npt.NDArray[np.float64]

SCHEMA = "pywinch-sensitivity"
SCHEMA_VERSION = 1
# linear: eq. (1) with θ scalar; phase: an unbalance of unknown phase, two parameters
# (a, b) with r_x = c_x (a cos θ − b sin θ), r_y = c_y (a sin θ + b cos θ), the table's
# entries being the cos (x) and sin (y) coefficients; feature: no window-mean model
# (the race defects), decided by bearing features, not estimated here.
MODELS = ("linear", "phase", "feature")
_SQRT3 = math.sqrt(3.0)
_STIFF_STEP = 1e-9  # [m] finite-difference step of the bearing contact stiffness


class SensitivityError(Error, ValueError):
    """A sensitivity table that is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class Regressor:
    """A per-sample signal φ from the measurements (SI), filtered at derivative ``order``."""

    name: str
    description: str
    measurements: tuple[str, ...]
    order: int
    compute: Callable[[Mapping[str, FloatArray], WinchModel], FloatArray]


def _stiffness(
    meas: Mapping[str, FloatArray], m: WinchModel, bearing: str, axis: str
) -> tuple[FloatArray, FloatArray]:
    """(∂F_x/∂axis, ∂F_y/∂axis) of a bearing's healthy contact forces [N/µm]."""
    xs, ys, shaft = (
        ("x_inn", "y_inn", "theta_r") if bearing == "1" else ("x_inn2", "y_inn2", "theta_d")
    )
    x, y = 1e-6 * meas[xs], 1e-6 * meas[ys]
    fx0, fy0 = _bearing_forces(x, y, meas[shaft], m)
    dx, dy = (_STIFF_STEP, 0.0) if axis == "x" else (0.0, _STIFF_STEP)
    fx1, fy1 = _bearing_forces(x + dx, y + dy, meas[shaft], m)
    assert fy0 is not None and fy1 is not None
    scale = 1e-6 / _STIFF_STEP  # per µm (the probes' unit)
    return (fx1 - fx0) * scale, (fy1 - fy0) * scale


# A probe bias g moves a bearing's measured position by g: its exact response is the secant
# F(p_m) − F(p_m − g) of the contact forces, not the tangent ∂F/∂p · g. The tangent fails
# where a ball is at the edge of contact — at hold with a loaded ball at the bottom, the
# side balls' x stiffness is near zero at the measured position while a bias of 0.2 µm
# lifts or presses one of them (measured: tangent 3.6 σ/µm, response 68 σ/µm). The secant
# stiffness is kept on this grid of biases [µm] (0: the tangent itself) and interpolated at
# the fitted bias (ranking.py); beyond the grid's ends, its last value.
SECANT_GRID = (-0.8, -0.4, -0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2, 0.4, 0.8)


def _secant(
    meas: Mapping[str, FloatArray], m: WinchModel, bearing: str, axis: str, g: float
) -> tuple[FloatArray, FloatArray]:
    """([F_x(p) − F_x(p − g e)] / g, the same for F_y) of a bearing's healthy contact
    forces at the measured position p, e the probe's axis, g [µm] [N/µm]."""
    xs, ys, shaft = (
        ("x_inn", "y_inn", "theta_r") if bearing == "1" else ("x_inn2", "y_inn2", "theta_d")
    )
    x, y = 1e-6 * meas[xs], 1e-6 * meas[ys]
    fx0, fy0 = _bearing_forces(x, y, meas[shaft], m)
    dx, dy = (1e-6 * g, 0.0) if axis == "x" else (0.0, 1e-6 * g)
    fx1, fy1 = _bearing_forces(x - dx, y - dy, meas[shaft], m)
    assert fy0 is not None and fy1 is not None
    return (fx0 - fx1) / g, (fy0 - fy1) / g


def _ones(meas: Mapping[str, FloatArray], m: WinchModel) -> FloatArray:
    return np.ones(len(next(iter(meas.values()))))


def _d_torque_d_ia(meas: Mapping[str, FloatArray], m: WinchModel) -> FloatArray:
    the = m.n_p * meas["theta_r"]  # T_em = k (cos θ_e i_β − sin θ_e i_α), i_β = √3(i_b + i_a/2)
    return m.torque_per_iq * (np.cos(the) * 0.5 * _SQRT3 - np.sin(the) * 1.5)


def _d_torque_d_theta(meas: Mapping[str, FloatArray], m: WinchModel) -> FloatArray:
    the = m.n_p * meas["theta_r"]
    i_alpha = 1.5 * meas["i_a"]
    i_beta = _SQRT3 * (meas["i_b"] + 0.5 * meas["i_a"])
    return m.torque_per_iq * m.n_p * (-np.sin(the) * i_beta - np.cos(the) * i_alpha)


def _wire_length(meas: Mapping[str, FloatArray], m: WinchModel) -> FloatArray:
    return m.L_0 + m.r_d * meas["theta_d"]


def _reg(
    name: str,
    description: str,
    measurements: tuple[str, ...],
    compute: Callable[[Mapping[str, FloatArray], WinchModel], FloatArray],
    order: int = 0,
) -> Regressor:
    return Regressor(name, description, measurements, order, compute)


REGRESSORS: dict[str, Regressor] = {
    r.name: r
    for r in (
        _reg("one", "a constant (an offset)", (), _ones),
        _reg(
            "i_alpha",
            "α current i_α = 3/2 i_a [A] (∂r8/∂R_s)",
            ("i_a",),
            lambda y, m: 1.5 * y["i_a"],
        ),
        _reg(
            "i_beta",
            "β current i_β = √3/2 (i_b − i_c) [A] (∂r9/∂R_s)",
            ("i_b", "i_c"),
            lambda y, m: 0.5 * _SQRT3 * (y["i_b"] - y["i_c"]),
        ),
        _reg(
            "omega_m",
            "rotor speed ω_m [rad/s] (viscous friction)",
            ("theta_r",),
            lambda y, m: y["theta_r"],
            1,
        ),
        _reg(
            "omega_d",
            "drum speed ω_d [rad/s] (viscous friction)",
            ("theta_d",),
            lambda y, m: y["theta_d"],
            1,
        ),
        _reg(
            "dT_dia",
            "∂T_em/∂i_a [N·m/A] (current bias through the torque)",
            ("theta_r",),
            _d_torque_d_ia,
        ),
        _reg(
            "dT_dtheta",
            "∂T_em/∂θ_r [N·m/rad] (rotor-angle bias through the torque)",
            ("i_a", "i_b", "theta_r"),
            _d_torque_d_theta,
        ),
        _reg(
            "dpsi_a_dtheta",
            "∂(ψ_R cos n_pθ_r)/∂θ_r, differentiated [V/rad] (rotor-angle bias in r8)",
            ("theta_r",),
            lambda y, m: -m.psi_R * m.n_p * np.sin(m.n_p * y["theta_r"]),
            1,
        ),
        _reg(
            "dpsi_b_dtheta",
            "∂(ψ_R sin n_pθ_r)/∂θ_r, differentiated [V/rad] (rotor-angle bias in r9)",
            ("theta_r",),
            lambda y, m: m.psi_R * m.n_p * np.cos(m.n_p * y["theta_r"]),
            1,
        ),
        _reg(
            "mesh_force",
            "measured mesh spring force C_k Δ [N] (a stiffness loss scales it)",
            ("theta_r", "theta_d"),
            lambda y, m: m.C_k * (m.r_p * y["theta_r"] - m.r_wh * y["theta_d"]),
        ),
        _reg(
            "k_w",
            "wire stiffness k_w = E_w A_w / L_w [N/m] (a depth bias, a drum-angle bias)",
            ("theta_d",),
            lambda y, m: m.E_w * m.A_w / _wire_length(y, m),
        ),
        _reg(
            "wire_force",
            "measured wire spring force k_w δ_w [N] (an area loss scales it)",
            ("theta_d", "z_pl"),
            lambda y, m: m.E_w * m.A_w / _wire_length(y, m) * (y["z_pl"] - _wire_length(y, m)),
        ),
        _reg(
            "cos_r",
            "cos θ_r (unbalance of bearing 1, x)",
            ("theta_r",),
            lambda y, m: np.cos(y["theta_r"]),
        ),
        _reg(
            "sin_r",
            "sin θ_r (unbalance of bearing 1, y)",
            ("theta_r",),
            lambda y, m: np.sin(y["theta_r"]),
        ),
        _reg(
            "cos_d",
            "cos θ_d (unbalance of bearing 2, x)",
            ("theta_d",),
            lambda y, m: np.cos(y["theta_d"]),
        ),
        _reg(
            "sin_d",
            "sin θ_d (unbalance of bearing 2, y)",
            ("theta_d",),
            lambda y, m: np.sin(y["theta_d"]),
        ),
        _reg(
            "k1_xx",
            "bearing 1 contact stiffness ∂F_x/∂x [N/µm] (x-probe bias in r20)",
            ("x_inn", "y_inn", "theta_r"),
            lambda y, m: _stiffness(y, m, "1", "x")[0],
        ),
        _reg(
            "k1_yx",
            "bearing 1 cross stiffness ∂F_y/∂x [N/µm] (x-probe bias in r21)",
            ("x_inn", "y_inn", "theta_r"),
            lambda y, m: _stiffness(y, m, "1", "x")[1],
        ),
        _reg(
            "k2_xy",
            "bearing 2 cross stiffness ∂F_x/∂y [N/µm] (y-probe bias in r38)",
            ("x_inn2", "y_inn2", "theta_d"),
            lambda y, m: _stiffness(y, m, "2", "y")[0],
        ),
        _reg(
            "k2_yy",
            "bearing 2 contact stiffness ∂F_y/∂y [N/µm] (y-probe bias in r39)",
            ("x_inn2", "y_inn2", "theta_d"),
            lambda y, m: _stiffness(y, m, "2", "y")[1],
        ),
    )
}


# The bearing stiffness regressors that have secants: (bearing, probe axis, force index).
_SECANT_OF = {
    "k1_xx": ("1", "x", 0),
    "k1_yx": ("1", "x", 1),
    "k2_xy": ("2", "y", 0),
    "k2_yy": ("2", "y", 1),
}


def secant_name(regressor: str, g: float) -> str:
    """The registered name of ``regressor``'s secant over a bias ``g`` [µm] (g = 0: the
    regressor itself)."""
    return regressor if g == 0.0 else f"{regressor}@{g:+g}"


def secant_regressors(regressor: str) -> tuple[tuple[float, str], ...]:
    """(g, name) of ``regressor``'s secants on :data:`SECANT_GRID` (none: it has none)."""
    if regressor not in _SECANT_OF:
        return ()
    return tuple((g, secant_name(regressor, g)) for g in SECANT_GRID)


def _secant_regressor(base: str, g: float) -> Regressor:
    bearing, axis, k = _SECANT_OF[base]
    reg = REGRESSORS[base]
    return Regressor(
        secant_name(base, g),
        f"secant of {base} over a {g:+g} µm bias [N/µm]",
        reg.measurements,
        0,
        lambda y, m: _secant(y, m, bearing, axis, g)[k],
    )


REGRESSORS.update(
    {
        secant_name(base, g): _secant_regressor(base, g)
        for base in _SECANT_OF
        for g in SECANT_GRID
        if g != 0.0
    }
)


def regressor_signals(
    meas: Mapping[str, FloatArray], model: WinchModel, names: Sequence[str]
) -> dict[str, FloatArray]:
    """The per-sample (unfiltered) regressors ``names`` from measurements in DBC units.

    The secants of a bearing axis are computed together: one contact-force evaluation for
    every bias of the grid (the same values as one by one)."""
    out: dict[str, FloatArray] = {}
    secants: dict[tuple[str, str], list[str]] = {}
    for n in names:
        base, _, g = n.partition("@")
        if g and base in _SECANT_OF:
            secants.setdefault(_SECANT_OF[base][:2], []).append(n)
        else:
            out[n] = np.asarray(REGRESSORS[n].compute(meas, model), dtype=np.float64)
    for (bearing, axis), wanted in secants.items():
        out |= _secants_of_axis(meas, model, bearing, axis, wanted)
    return out


def _secants_of_axis(
    meas: Mapping[str, FloatArray], m: WinchModel, bearing: str, axis: str, names: list[str]
) -> dict[str, FloatArray]:
    """The secant regressors ``names`` of one bearing's probe axis, in one evaluation."""
    xs, ys, shaft = (
        ("x_inn", "y_inn", "theta_r") if bearing == "1" else ("x_inn2", "y_inn2", "theta_d")
    )
    x, y = 1e-6 * meas[xs], 1e-6 * meas[ys]
    n = len(x)
    grid = [g for g in SECANT_GRID if g != 0.0]
    shift = 1e-6 * np.array(grid)[:, None]
    xa = (x[None, :] - shift).ravel() if axis == "x" else np.tile(x, len(grid))
    ya = (y[None, :] - shift).ravel() if axis == "y" else np.tile(y, len(grid))
    fx0, fy0 = _bearing_forces(x, y, meas[shaft], m)
    fx1, fy1 = _bearing_forces(xa, ya, np.tile(meas[shaft], len(grid)), m)
    assert fy0 is not None and fy1 is not None
    out: dict[str, FloatArray] = {}
    for k, g in enumerate(grid):
        sx = (fx0 - fx1[k * n : (k + 1) * n]) / g
        sy = (fy0 - fy1[k * n : (k + 1) * n]) / g
        for base, (b, a, index) in _SECANT_OF.items():
            name = secant_name(base, g)
            if b == bearing and a == axis and name in names:
                out[name] = sx if index == 0 else sy
    return out


class RegressorBank:
    """Filtered regressors W_k[s^o F_r φ] per (residual, regressor), block by block.

    Each pair is filtered with its residual's F_r (time constant of the generator) at the
    regressor's derivative order, with state carried from block to block (the first block
    starts at rest), so the window means do not depend on how the samples are split."""

    def __init__(self, pairs: Sequence[tuple[str, str]], dt: float, window: int) -> None:
        """``pairs``: (residual, regressor) names; ``window``: samples per decision window."""
        unknown = [p for p in pairs if p[0] not in GENERATORS or p[1] not in REGRESSORS]
        if unknown:
            raise SensitivityError(f"unknown residual or regressor in {unknown}")
        self.pairs = list(dict.fromkeys(pairs))
        self.window = window
        filters = {
            tau: DerivativeFilter(tau, dt)
            for tau in sorted({GENERATORS[r].tau for r, _ in self.pairs})
        }
        # pairs filtered by the same (τ, order) are filtered together, one row each
        groups: dict[tuple[float, int], list[tuple[str, str]]] = {}
        for r, phi in self.pairs:
            groups.setdefault((GENERATORS[r].tau, REGRESSORS[phi].order), []).append((r, phi))
        self._groups = [
            _FilterRows(filters[tau], order, rows) for (tau, order), rows in groups.items()
        ]
        self._carry: FloatArray | None = None  # pairs × the partial window's samples
        self._order = [p for g in self._groups for p in g.rows]

    def reset(self) -> None:
        """Forget the filter states and any partial window."""
        for g in self._groups:
            g.restart(None)
        self._carry = None

    def restart(self, residuals: Collection[str]) -> None:
        """Restart the filters of ``residuals``' pairs (where their residuals' filters
        restart), keeping the partial window so the windows stay aligned with the
        residuals'."""
        drop = set(residuals)
        for g in self._groups:
            g.restart(drop)

    def push(
        self, meas: Mapping[str, FloatArray], model: WinchModel
    ) -> dict[tuple[str, str], FloatArray]:
        """The window means completed by this block, per pair (all pairs have as many)."""
        names = sorted({phi for _, phi in self.pairs})
        raw = regressor_signals(meas, model, names)
        y = np.concatenate([g.apply(raw) for g in self._groups])
        if self._carry is not None:
            y = np.concatenate([self._carry, y], axis=1)
        n = y.shape[1] // self.window * self.window
        self._carry = y[:, n:]
        means = y[:, :n].reshape(len(y), -1, self.window).mean(axis=2)
        return {p: means[k] for k, p in enumerate(self._order)}


class _FilterRows:
    """s^order F(s) on several signals at once, each row keeping its own state (a row
    restarted starts again at rest for its next block's first sample)."""

    def __init__(self, filt: DerivativeFilter, order: int, rows: list[tuple[str, str]]) -> None:
        self.num = filt.numerators[order]
        self.den = filt.denominator
        self.rows = rows
        self.zi0 = np.asarray(filt.unit_states[order], dtype=np.float64)
        self.state: FloatArray | None = None
        self.fresh = np.ones(len(rows), dtype=bool)

    def restart(self, residuals: Collection[str] | None) -> None:
        for k, (r, _) in enumerate(self.rows):
            if residuals is None or r in residuals:
                self.fresh[k] = True

    def apply(self, raw: Mapping[str, FloatArray]) -> FloatArray:
        u = np.stack([raw[phi] for _, phi in self.rows])
        if self.state is None:
            self.state = np.zeros((len(self.rows), len(self.zi0)))
        if u.shape[1] == 0:
            return u
        if self.fresh.any():
            self.state[self.fresh] = self.zi0[None, :] * u[self.fresh, :1]
            self.fresh[:] = False
        y, self.state = _lfilter(self.num, self.den, u, self.state)
        out: FloatArray = np.asarray(y, dtype=np.float64)
        return out


@dataclass(frozen=True)
class Entry:
    """One residual's response to one fault: θ · Σ_j coef_j · W[F_r φ_j]."""

    residual: str
    regressors: tuple[str, ...]
    coef: tuple[float, ...]
    rel_error: float  # rms misfit / rms response on the held-out runs
    tolerance: float  # the generator's bound on rel_error for this entry
    response_sigma: float  # rms held-out response at the full size, in calibrated σ
    windows: int  # training windows the coefficients were fitted on


@dataclass(frozen=True)
class FaultSensitivity:
    """A fault's parameter θ and the residuals it moves."""

    fault: str
    quantity: str  # what θ is
    unit: str  # θ's unit
    model: str  # one of MODELS
    sign: int  # +1: physics makes θ ≥ 0 (a loss, a friction increase); 0: either
    full: float  # the reference ("full") size the table was fitted at, θ units
    report_unit: str  # the unit a technician reads (estimation)
    report_scale: float  # θ · report_scale in report_unit
    entries: tuple[Entry, ...]
    note: str = ""


@dataclass(frozen=True)
class SensitivityTable:
    """The shipped fault sensitivity table."""

    window: int
    profiles: tuple[str, ...]
    faults: Mapping[str, FaultSensitivity]
    source: str = ""

    def pairs(self) -> list[tuple[str, str]]:
        """Every (residual, regressor) the table needs, in table order (with the secants
        of the bearing stiffness regressors, :data:`SECANT_GRID`)."""
        out: list[tuple[str, str]] = []
        for fs in self.faults.values():
            for e in fs.entries:
                for phi in e.regressors:
                    out.append((e.residual, phi))
                    out += [(e.residual, name) for _, name in secant_regressors(phi)]
        return list(dict.fromkeys(out))


def default_sensitivity_path() -> Path:
    """The shipped table for the default plant."""
    return Path(str(resources.files("pywinch") / "data" / "sensitivity.toml"))


def _entry(raw: Mapping[str, object]) -> Entry:
    regs = tuple(str(x) for x in raw["regressors"])  # type: ignore[attr-defined]
    coef = tuple(float(x) for x in raw["coef"])  # type: ignore[attr-defined]
    return Entry(
        str(raw["residual"]),
        regs,
        coef,
        float(raw["rel_error"]),  # type: ignore[arg-type]
        float(raw["tolerance"]),  # type: ignore[arg-type]
        float(raw["response_sigma"]),  # type: ignore[arg-type]
        int(raw["windows"]),  # type: ignore[call-overload]
    )


def validate_table(table: SensitivityTable) -> None:
    """Check names, sizes and the certified errors; raise SensitivityError."""
    if table.window <= 0:
        raise SensitivityError("window must be > 0")
    for f, fs in table.faults.items():
        if fs.model not in MODELS:
            raise SensitivityError(f"{f}: model {fs.model!r} is not one of {MODELS}")
        if fs.sign not in (0, 1) or not (fs.full > 0 and fs.report_scale > 0):
            raise SensitivityError(f"{f}: sign must be 0 or 1, full and report scale > 0")
        if (fs.model == "feature") != (not fs.entries):
            raise SensitivityError(f"{f}: a {fs.model} model with {len(fs.entries)} entries")
        if fs.model == "phase" and len(fs.entries) != 2:
            raise SensitivityError(f"{f}: a phase model needs its x and y entries")
        for e in fs.entries:
            where = f"{f}/{e.residual}"
            if e.residual not in GENERATORS:
                raise SensitivityError(f"{where}: no such residual generator")
            unknown = [p for p in e.regressors if p not in REGRESSORS]
            if unknown or len(e.coef) != len(e.regressors) or not e.regressors:
                raise SensitivityError(f"{where}: regressors {list(e.regressors)} / coef")
            if not all(math.isfinite(c) for c in e.coef):
                raise SensitivityError(f"{where}: coefficients must be finite")
            if not (0 <= e.rel_error <= e.tolerance):
                raise SensitivityError(
                    f"{where}: held-out error {e.rel_error:.3f} exceeds its tolerance "
                    f"{e.tolerance:.3f} (regenerate: make sensitivity)"
                )


def load_sensitivity(path: str | Path | None = None) -> SensitivityTable:
    """Load and check a sensitivity table (default: the shipped one)."""
    p = Path(path) if path is not None else default_sensitivity_path()
    try:
        data = load_toml(p, "sensitivity table", " (make one with make sensitivity)")
    except TextFileError as exc:
        raise SensitivityError(str(exc)) from None
    if data.get("schema") != SCHEMA or data.get("schema_version") != SCHEMA_VERSION:
        raise SensitivityError(f"{p}: not a {SCHEMA} v{SCHEMA_VERSION} file")
    try:
        faults = {
            str(name): FaultSensitivity(
                str(name),
                str(v["quantity"]),
                str(v["unit"]),
                str(v["model"]),
                int(v["sign"]),
                float(v["full"]),
                str(v["report_unit"]),
                float(v["report_scale"]),
                tuple(_entry(e) for e in v.get("entries", [])),
                str(v.get("note", "")),
            )
            for name, v in data["faults"].items()
        }
        table = SensitivityTable(
            int(data["window"]), tuple(str(x) for x in data["profiles"]), faults, str(p)
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise SensitivityError(f"{p}: malformed sensitivity table: {exc!r}") from None
    try:
        validate_table(table)
    except SensitivityError as exc:
        raise SensitivityError(f"{p}: {exc}") from None
    return table


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def sensitivity_text(table: SensitivityTable, header: Sequence[str] = ()) -> str:
    """The table as TOML (what ``make sensitivity`` writes; :func:`load_sensitivity`
    reads it back to the same table)."""
    lines = [f"# {h}" for h in header]
    lines += [
        f'schema = "{SCHEMA}"',
        f"schema_version = {SCHEMA_VERSION}",
        'regenerate = "make sensitivity"',
        f"window = {table.window}",
        "profiles = [" + ", ".join(_toml_str(p) for p in table.profiles) + "]",
    ]
    for f, fs in table.faults.items():
        lines += [
            "",
            f"[faults.{f}]",
            f"quantity = {_toml_str(fs.quantity)}",
            f"unit = {_toml_str(fs.unit)}",
            f"model = {_toml_str(fs.model)}",
            f"sign = {fs.sign}",
            f"full = {fs.full!r}",
            f"report_unit = {_toml_str(fs.report_unit)}",
            f"report_scale = {fs.report_scale!r}",
        ]
        if fs.note:
            lines.append(f"note = {_toml_str(fs.note)}")
        for e in fs.entries:
            lines += [
                "",
                f"[[faults.{f}.entries]]",
                f"residual = {_toml_str(e.residual)}",
                "regressors = [" + ", ".join(_toml_str(r) for r in e.regressors) + "]",
                "coef = [" + ", ".join(repr(c) for c in e.coef) + "]",
                f"rel_error = {e.rel_error!r}",
                f"tolerance = {e.tolerance!r}",
                f"response_sigma = {e.response_sigma!r}",
                f"windows = {e.windows}",
            ]
    return "\n".join(lines) + "\n"
