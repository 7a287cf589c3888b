"""State-variable filters: filtered signals and their first and second time derivatives.

Residuals of the winch's analytical redundancy relations contain derivatives of measured
signals (dθ_r/dt, d²z/dt², …). Raw finite differences of quantised samples are noise; instead
every term of a residual passes through the same low-pass filter F(s) = 1/(τs + 1)³, and a
term that needs the k-th derivative takes s^k F(s) of its signal (proper, since k ≤ 2 < 3).
Because F is linear and applied to every term alike, a relation that holds for the signals
holds for the filtered terms, with a known bandwidth 1/τ and no differentiation of noise
beyond it.

Discretisation: scipy's first-order-hold (triangle) method, so that piecewise-linear sample
reconstruction, not a staircase, is filtered: s F and F stay consistent to O((ωT)²), where a
zero-order hold would leave an O(ωT) half-sample skew between a term and its derivative.
Blocks are filtered with scipy's compiled lfilter routine carrying the filter state, so
feeding a signal in one block or in many gives the same result. ``ResidualBank`` runs every
term of a set of residual generators (residuals.py) through these filters, block by block.

Start-up: importing ``scipy.signal`` costs 1.5-2 s (it imports scipy.stats, interpolate,
optimize, …), more than a short replay's work. So this module never imports it on the
common path: the coefficients of the filters the residual generators use at the drive's
1 ms sample time come from :mod:`pywinch.diagnosis.filter_table` (generated with scipy by
``tools/gen_filter_table.py``, checked bit for bit against :func:`design_with_scipy` by the
tests), and the filter itself is scipy's compiled ``_linear_filter`` loaded from its
extension module alone (:func:`_load_linear_filter`). Any other (τ, dt) is designed with
scipy.signal, imported then.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from pywinch.diagnosis.filter_table import FILTER_TABLE

if TYPE_CHECKING:
    from pywinch.diagnosis.model import WinchModel
    from pywinch.diagnosis.residuals import ResidualGenerator

FloatArray = npt.NDArray[np.float64]

__all__ = ["DerivativeFilter", "FilterBank", "ResidualBank", "design_with_scipy"]

#: (numerators of F, s·F, s²·F; denominator; lfilter_zi of each numerator, for a unit step)
Design = tuple[
    tuple[FloatArray, FloatArray, FloatArray], FloatArray, tuple[FloatArray, FloatArray, FloatArray]
]


def design_with_scipy(tau: float, dt: float) -> Design:
    """The filters of :class:`DerivativeFilter` designed with scipy.signal (the reference
    that ``tools/gen_filter_table.py`` tabulates): the controllable canonical form of
    a³/(s + a)³ with outputs a³·x, a³·ẋ, a³·ẍ, discretised with a first-order hold."""
    from scipy import signal  # 1.5-2 s of imports: only for a (τ, dt) not in the table

    a = 1.0 / tau
    a_mat = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-(a**3), -3 * a**2, -3 * a]])
    b_mat = np.array([[0.0], [0.0], [1.0]])
    c_mat = a**3 * np.eye(3)
    d_mat = np.zeros((3, 1))
    ad, bd, cd, dd, _ = signal.cont2discrete((a_mat, b_mat, c_mat, d_mat), dt, "foh")
    nums = []
    den = np.ones(1)
    for k in range(3):
        num, den = signal.ss2tf(ad, bd, cd[k : k + 1], dd[k : k + 1])
        nums.append(np.asarray(num[0], dtype=np.float64))
    den = np.asarray(den, dtype=np.float64)
    zis = [np.asarray(signal.lfilter_zi(num, den), dtype=np.float64) for num in nums]
    return (nums[0], nums[1], nums[2]), den, (zis[0], zis[1], zis[2])


def _design(tau: float, dt: float) -> Design:
    """The tabulated design of (τ, dt), else scipy's."""
    hit = FILTER_TABLE.get((tau, dt))
    if hit is None:
        return design_with_scipy(tau, dt)
    nums, den, zis = hit
    arr = [np.array(v, dtype=np.float64) for v in (*nums, den, *zis)]
    return (arr[0], arr[1], arr[2]), arr[3], (arr[4], arr[5], arr[6])


@dataclass(frozen=True)
class DerivativeFilter:
    """Discrete transfer functions of F, s·F and s²·F for F = 1/(τs+1)³ at sample time dt."""

    tau: float
    dt: float
    numerators: tuple[FloatArray, FloatArray, FloatArray] = field(init=False, repr=False)
    denominator: FloatArray = field(init=False, repr=False)
    #: lfilter_zi of each numerator: the state at rest for a unit input.
    unit_states: tuple[FloatArray, FloatArray, FloatArray] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        if not (self.tau > 0 and self.dt > 0):
            raise ValueError("filter time constant and sample time must be > 0")
        nums, den, zis = _design(self.tau, self.dt)
        object.__setattr__(self, "numerators", nums)
        object.__setattr__(self, "denominator", den)
        object.__setattr__(self, "unit_states", zis)

    def initial_state(self, order: int, value: float) -> FloatArray:
        """Filter state at rest for a signal that has been constant at ``value``."""
        return np.asarray(self.unit_states[order] * value, dtype=np.float64)


class FilterBank:
    """Filters named signals at derivative orders, keeping each (signal, order)'s state."""

    def __init__(self, filt: DerivativeFilter) -> None:
        self.filter = filt
        self._state: dict[tuple[str, int], FloatArray] = {}

    def reset(self, names: Collection[str] | None = None) -> None:
        """Forget the filter states of the signals ``names`` (default all), e.g. after a
        gap: their next block starts at rest."""
        if names is None:
            self._state.clear()
        else:
            drop = set(names)
            self._state = {k: v for k, v in self._state.items() if k[0] not in drop}

    def apply(self, name: str, order: int, u: FloatArray) -> FloatArray:
        """s^order F(s) applied to the block ``u`` of signal ``name``."""
        key = (name, order)
        zi = self._state.get(key)
        if zi is None:
            zi = self.filter.initial_state(order, float(u[0]) if len(u) else 0.0)
        b, a = self.filter.numerators[order], self.filter.denominator
        if len(u) == 0:  # lfilter's own answer (it zeroes the state): kept as it was
            from scipy import signal

            y, zf = signal.lfilter(b, a, u, zi=zi)
        else:
            y2, zf2 = _lfilter(b, a, np.asarray(u, dtype=np.float64)[None, :], zi[None, :])
            y, zf = y2[0], zf2[0]
        self._state[key] = zf
        return np.asarray(y, dtype=np.float64)


@dataclass
class _Group:
    """The rows (residual, signal) filtered by one (τ, derivative order) filter."""

    numerator: FloatArray
    denominator: FloatArray
    filt: DerivativeFilter
    order: int
    rows: list[tuple[str, str]]
    state: FloatArray | None = None  # rows × filter order, while its plan is the hot one


@dataclass
class _Plan:
    """How a set of active residuals is computed: filter groups and each residual's sum."""

    groups: list[_Group]
    sums: list[tuple[str, list[tuple[float, int, int]]]]  # name, [(coef, group, row)]
    signals: frozenset[str]  # the algebraic signals the residuals read


class ResidualBank:
    """Computes a set of residuals block by block, keeping every filter's state.

    Every (residual, signal, derivative order) has its own filter state, so that one
    residual can restart without disturbing another that filters the same signal. The rows
    that share a filter (the same τ and order) are filtered in one call over a 2-D array:
    the same arithmetic row by row, a fraction of the per-call overhead, which dominates for
    the short blocks of the live service. While the set of active residuals stays the same
    (the live service's steady state), the states stay in their groups' arrays; they go
    back to the per-row store when the set changes or residuals restart.
    """

    def __init__(self, generators: list[ResidualGenerator], model: WinchModel, dt: float) -> None:
        self.generators = generators
        self.model = model
        self._terms = {g.name: g.terms(model) for g in generators}
        self._filters = {g.tau: DerivativeFilter(g.tau, dt) for g in generators}
        self._tau = {g.name: g.tau for g in generators}
        self._state: dict[tuple[str, str, int], FloatArray] = {}
        self._plans: dict[tuple[str, ...], _Plan] = {}
        self._hot: _Plan | None = None

    def set_model(self, model: WinchModel) -> None:
        """New model parameters (e.g. the payload mass the drive reports); filters are kept."""
        self._store()
        self.model = model
        self._terms = {g.name: g.terms(model) for g in self.generators}
        self._plans.clear()

    def reset(self, names: list[str] | None = None) -> None:
        """Restart the filters of ``names`` (default all), e.g. after a measurement gap."""
        self._store()
        drop = set(names) if names is not None else set(self._tau)
        self._state = {k: v for k, v in self._state.items() if k[0] not in drop}

    def _store(self) -> None:
        """The hot plan's filter states back into the per-row store."""
        if self._hot is not None:
            for group in self._hot.groups:
                if group.state is not None:
                    for k, (name, sig) in enumerate(group.rows):
                        self._state[(name, sig, group.order)] = group.state[k]
                    group.state = None
            self._hot = None

    def _plan(self, names: tuple[str, ...]) -> _Plan:
        plan = self._plans.get(names)
        if plan is None:
            rows: dict[tuple[float, int], list[tuple[str, str]]] = {}
            for name in names:
                for term in self._terms[name]:
                    group = rows.setdefault((self._tau[name], term.order), [])
                    if (name, term.signal) not in group:  # each row advances its filter once
                        group.append((name, term.signal))
            keys = list(rows)
            groups = [
                _Group(
                    self._filters[tau].numerators[order],
                    self._filters[tau].denominator,
                    self._filters[tau],
                    order,
                    rows[(tau, order)],
                )
                for tau, order in keys
            ]
            sums = []
            for name in names:
                terms = []
                for t in self._terms[name]:
                    g = keys.index((self._tau[name], t.order))
                    terms.append((t.coef, g, groups[g].rows.index((name, t.signal))))
                sums.append((name, terms))
            signals = frozenset(t.signal for name in names for t in self._terms[name])
            plan = _Plan(groups, sums, signals)
            self._plans[names] = plan
        return plan

    def signals(self, names: list[str]) -> frozenset[str]:
        """The algebraic signals the residuals ``names`` read."""
        return self._plan(tuple(names)).signals

    def compute(self, signals: Mapping[str, FloatArray], names: list[str]) -> dict[str, FloatArray]:
        """Residual blocks for ``names`` from a block of algebraic signals."""
        plan = self._plan(tuple(names))
        if self._hot is not plan:
            self._store()
            self._hot = plan
        outputs: list[FloatArray] = []
        for group in plan.groups:
            x = np.array([signals[sig] for _, sig in group.rows])
            if group.state is None:
                states: list[FloatArray] = []
                for k, (name, sig) in enumerate(group.rows):
                    held = self._state.pop((name, sig, group.order), None)
                    if held is None:
                        first = float(x[k, 0]) if x.shape[1] else 0.0
                        held = group.filt.initial_state(group.order, first)
                    states.append(held)
                group.state = np.array(states)
            y, group.state = _lfilter(group.numerator, group.denominator, x, group.state)
            outputs.append(y)
        out: dict[str, FloatArray] = {}
        for name, terms in plan.sums:
            coef, g, k = terms[0]
            r = coef * outputs[g][k]
            for coef, g, k in terms[1:]:
                r = r + coef * outputs[g][k]
            out[name] = r
        return out


def _load_linear_filter() -> Any:
    """scipy's compiled routine behind lfilter, ``scipy.signal._sigtools._linear_filter``,
    loaded from its extension module without importing the ``scipy.signal`` package (which
    imports 1.5-2 s of scipy). None if this scipy has no such module (then lfilter is used).

    The extension module needs only numpy; it is loaded under its own name, not entered in
    ``sys.modules`` (an ``import scipy.signal`` later loads its own copy, as it would have)."""
    import importlib.machinery
    import importlib.util
    import sys
    from pathlib import Path

    name = "scipy.signal._sigtools"
    loaded = sys.modules.get(name)
    if loaded is not None:
        return getattr(loaded, "_linear_filter", None)
    try:
        spec = importlib.util.find_spec("scipy")
        if spec is None or spec.origin is None:
            return None
        folder = Path(spec.origin).parent / "signal"
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = folder / f"_sigtools{suffix}"
            if path.is_file():
                loader = importlib.machinery.ExtensionFileLoader(name, str(path))
                module_spec = importlib.util.spec_from_loader(name, loader)
                if module_spec is None:
                    return None
                module = importlib.util.module_from_spec(module_spec)
                loader.exec_module(module)
                return getattr(module, "_linear_filter", None)
    except (ImportError, OSError):  # pragma: no cover - another scipy layout
        return None
    return None  # pragma: no cover - another scipy layout


_linear_filter = _load_linear_filter()


def _lfilter(
    b: FloatArray, a: FloatArray, x: FloatArray, zi: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``scipy.signal.lfilter(b, a, x, axis=1, zi=zi)`` for float64 arrays.

    lfilter's own work for a denominator of order > 0 is one call of scipy's compiled
    ``_linear_filter``; its argument handling costs 4x that call on a live block of ten
    samples (measured: 6.9 against 1.8 µs), and importing it costs 1.5-2 s of start-up.
    The compiled routine is called directly when this scipy has it (the results are the
    same, bit for bit: tested).
    """
    if x.shape[1] == 0:  # no samples: the state is unchanged (lfilter would zero it)
        return x.copy(), zi
    if _linear_filter is not None:
        y, zf = _linear_filter(b, a, x, 1, zi)
    else:  # pragma: no cover - another scipy layout
        from scipy import signal

        y, zf = signal.lfilter(b, a, x, axis=1, zi=zi)
    return y, zf
