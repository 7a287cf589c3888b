"""Residual generators: the winch's analytical redundancy relations, realised on samples.

Each generator is one relation of the structural model (docs/structure.md) solved for zero,
written as a sum of terms ``coef · s^k F(s) [signal]``: ``signal`` is an algebraic function
of the measurements at one sample (e.g. the electromagnetic torque from the currents and the
rotor angle), ``k`` the derivative order it needs and F(s) = 1/(τs+1)³ the residual's
state-variable filter (filters.py). The generator lists the constraints of the structural
model it uses; a test ties these to the design's MSO sets, so the runtime residual and the
structural analysis cannot drift apart. docs/diagnosis.md gives every equation.

``ResidualStage`` is the pipeline's residual stage: measurements in, residual blocks out,
with the residuals whose sensors are LOST suspended and restarted when they come back.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from pywinch.diagnosis.filters import ResidualBank, _lfilter
from pywinch.diagnosis.model import WinchModel

if TYPE_CHECKING:
    from pywinch.diagnosis.assembly import Block, SampleQuality

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "GENERATORS",
    "ResidualBank",
    "ResidualBlock",
    "ResidualGenerator",
    "ResidualStage",
    "Term",
    "algebraic_signals",
]
__all__ += ["_lfilter"]  # moved to filters.py with ResidualBank, imported from here by tests

BoolArray = npt.NDArray[np.bool_]

SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True)
class Term:
    """coef · s^order F(s) [signal]."""

    coef: float
    signal: str
    order: int = 0


@dataclass(frozen=True)
class ResidualGenerator:
    """One analytical redundancy relation as a filtered residual."""

    name: str
    description: str
    unit: str
    constraints: frozenset[str]
    measurements: tuple[str, ...]
    tau: float  # state-variable filter time constant [s]
    equation: str

    def terms(self, m: WinchModel) -> tuple[Term, ...]:
        """The relation's terms for the model's parameters."""
        return _TERMS[self.name](m)


@functools.cache
def _ball_angles(n_b: int) -> FloatArray:
    """The balls' angular offsets 2πj/N_b as a column."""
    return (2.0 * math.pi * np.arange(n_b) / n_b)[:, None]


def _bearing_forces(
    x: FloatArray, y: FloatArray, shaft: FloatArray, m: WinchModel, fy: bool = True
) -> tuple[FloatArray, FloatArray | None]:
    """Σ F_j cos θ_j, Σ F_j sin θ_j of the healthy bearing (eq. 3.16-3.18, C22, C23).

    All N_b balls at once (balls × samples): a few array operations a block instead of a
    few per ball, which is what a live block of ten samples pays for."""
    th = (m.k_cage * shaft)[None, :] + _ball_angles(m.N_b)
    c, s = np.cos(th), np.sin(th)
    d = np.maximum(x * c + y * s, 0.0)
    f = m.C_eq * d * np.sqrt(d)
    return (f * c).sum(axis=0), (f * s).sum(axis=0) if fy else None


def algebraic_signals(
    meas: Mapping[str, FloatArray],
    m: WinchModel,
    last: dict[str, float] | None = None,
    wanted: AbstractSet[str] | None = None,
    dt: float = 1e-3,
) -> dict[str, FloatArray]:
    """Per-sample algebraic signals (SI) from measurements in the DBC's units.

    Only the signals whose measurements are present are computed, and of those only the
    ``wanted`` ones (default all). ``last`` carries the previous block's last samples (for
    the one backward difference), so that a signal is the same whether the samples come in
    one block or in many; ``dt`` is the sample time [s] of that difference.
    """

    def want(*names: str) -> bool:
        return wanted is None or not wanted.isdisjoint(names)

    shared: dict[str, FloatArray] = {}

    def sin_th_e() -> FloatArray:  # sin n_p θ_r, used by two groups
        if "sin" not in shared:
            shared["sin"] = np.sin(m.n_p * meas["theta_r"])
        return shared["sin"]

    out: dict[str, FloatArray] = {}
    n = len(next(iter(meas.values())))
    out["one"] = np.ones(n)
    has = meas.keys()
    if {"i_a", "i_b", "i_c"} <= has and want("i_sum"):
        out["i_sum"] = meas["i_a"] + meas["i_b"] + meas["i_c"]  # C5-C7
    if {"v_a", "v_b", "v_c", "i_a", "theta_r"} <= has and want("lam_alpha", "e_alpha"):
        v_alpha = meas["v_a"] - 0.5 * meas["v_b"] - 0.5 * meas["v_c"]  # C1
        i_alpha = 1.5 * meas["i_a"]  # C5
        # d/dt of ψ_R cos n_pθ_r is −ω_e ψ_β (C15, C16, d3): with d1, C8 reads
        # d(L i_α + ψ_R cos n_pθ_r)/dt = v_α − R_s i_α
        psi_alpha = m.psi_R * np.cos(m.n_p * meas["theta_r"])
        out["lam_alpha"] = m.L_s * i_alpha + psi_alpha
        out["e_alpha"] = v_alpha - m.R_s * i_alpha  # C8, fe1
    if {"v_b", "v_c", "i_b", "i_c", "theta_r"} <= has and want("lam_beta", "e_beta"):
        v_beta = 0.5 * SQRT3 * (meas["v_b"] - meas["v_c"])  # C2
        i_beta = 0.5 * SQRT3 * (meas["i_b"] - meas["i_c"])  # C6, C7
        # d/dt of ψ_R sin n_pθ_r is ω_e ψ_α (C14, C16, d3): C9 with d2
        psi_beta = m.psi_R * sin_th_e()
        out["lam_beta"] = m.L_s * i_beta + psi_beta
        out["e_beta"] = v_beta - m.R_s * i_beta  # C9, fe1
    if {"i_a", "i_b", "theta_r"} <= has and want("T_em"):
        # from i_a and i_b only (C5, C6): with i_c as well the rotor residuals would have
        # structural redundancy 2 (i_a + i_b + i_c = 0 is r7's)
        i_alpha = 1.5 * meas["i_a"]  # C5
        i_beta = SQRT3 * (meas["i_b"] + 0.5 * meas["i_a"])  # C6 with C5
        # C10 with C14, C15
        cos_th_e = np.cos(m.n_p * meas["theta_r"])
        out["T_em"] = m.torque_per_iq * (cos_th_e * i_beta - sin_th_e() * i_alpha)
    if "theta_r" in has:
        out["theta_r"] = np.asarray(meas["theta_r"], dtype=np.float64)
    if "theta_d" in has:
        out["theta_d"] = np.asarray(meas["theta_d"], dtype=np.float64)
    if {"theta_r", "theta_d"} <= has and want("mesh"):
        out["mesh"] = m.r_p * meas["theta_r"] - m.r_wh * meas["theta_d"]  # C29 deflection
    if "z_pl" in has:
        out["z"] = np.asarray(meas["z_pl"], dtype=np.float64)
    if {"z_pl", "theta_d"} <= has:
        theta_d = meas["theta_d"]
        prev = last.get("theta_d", float(theta_d[0])) if last is not None else float(theta_d[0])
        if last is not None and len(theta_d):  # carried over whether or not used now
            last["theta_d"] = float(theta_d[-1])
    if {"z_pl", "theta_d"} <= has and want("wire_spring", "delta_over_L", "delta_dL"):
        length = m.L_0 + m.r_d * meas["theta_d"]
        delta = meas["z_pl"] - length  # C26 (elongation)
        ea = m.E_w * m.A_w
        out["wire_spring"] = ea / length * delta  # C25, C31
        out["delta_over_L"] = delta / length
        # b_w δ' = τ_w E A δ'/L = τ_w E A [d(δ/L)/dt + δ r_d θ_d'/L²]  (C25, C27, C32); the
        # second part takes θ_d' as a backward difference [rad/s]. It is small on a long
        # wire only: τ_w m g v / L, 1.3σ of r33 hoisting 40 kg at 0.3 m/s through 1.5 m
        # (without the 1/dt it was 1000x too small, and short wires raised false r33).
        dtheta = np.diff(theta_d, prepend=prev)  # the previous block's last sample carries over
        out["delta_dL"] = delta * m.r_d * (dtheta / dt) / length**2
    for suffix, xs, ys, shaft in (
        ("1", "x_inn", "y_inn", "theta_r"),
        ("2", "x_inn2", "y_inn2", "theta_d"),
    ):
        names = ("x" + suffix, "y" + suffix, "Fx" + suffix, "Fy" + suffix)
        if {xs, ys, shaft} <= has and want(*names):
            x = 1e-6 * meas[xs]  # µm → m
            y = 1e-6 * meas[ys]
            fx, fy = _bearing_forces(x, y, meas[shaft], m, fy=want(names[3]))
            out[names[0]] = x
            out[names[1]] = y
            out[names[2]] = fx
            if fy is not None:
                out[names[3]] = fy
    return out


def _r7(m: WinchModel) -> tuple[Term, ...]:
    return (Term(1.0, "i_sum"),)


def _r8(m: WinchModel) -> tuple[Term, ...]:
    return (Term(1.0, "lam_alpha", 1), Term(-1.0, "e_alpha"))


def _r9(m: WinchModel) -> tuple[Term, ...]:
    return (Term(1.0, "lam_beta", 1), Term(-1.0, "e_beta"))


def _rotor_side(m: WinchModel, scale: float) -> tuple[Term, ...]:
    """scale · (T_em − b ω_m − J_r ω̇_m) = scale · r_p F_sd  (C10, C11, C28, d3, d4)."""
    return (
        Term(scale, "T_em"),
        Term(-scale * m.b_friction, "theta_r", 1),
        Term(-scale * m.J_r, "theta_r", 2),
    )


def _drum_side(m: WinchModel, scale: float) -> tuple[Term, ...]:
    """scale · (J_wd ω̇_d + μ ω_d − r_d F_w) with F_w = m (g − z'') = scale · r_wh F_sd
    (C24 + C30, C33, C34, d9..d12)."""
    return (
        Term(scale * m.J_wd, "theta_d", 2),
        Term(scale * m.mu_wh, "theta_d", 1),
        Term(-scale * m.r_d * m.m_pl * m.g, "one"),
        Term(scale * m.r_d * m.m_pl, "z", 2),
    )


def _r11(m: WinchModel) -> tuple[Term, ...]:
    # Rotor and drum torque balance across the gear, F_sd eliminated: [N·m at the drum].
    return (*_rotor_side(m, m.r_wh / m.r_p), *_drum_side(m, -1.0))


def _r12(m: WinchModel) -> tuple[Term, ...]:
    # Mesh force from the rotor balance against the compliant mesh: [N].
    return (*_rotor_side(m, 1.0 / m.r_p), Term(-m.C_k, "mesh"), Term(-m.c_mesh, "mesh", 1))


def _r30(m: WinchModel) -> tuple[Term, ...]:
    # Mesh force from the drum balance against the compliant mesh: [N].
    return (*_drum_side(m, 1.0 / m.r_wh), Term(-m.C_k, "mesh"), Term(-m.c_mesh, "mesh", 1))


def _r33(m: WinchModel) -> tuple[Term, ...]:
    # Payload (C33) against the wire (C25-C27, C31, C32, C34): [N].
    ea_tau = m.wire_damping_time * m.E_w * m.A_w
    return (
        Term(m.m_pl * m.g, "one"),
        Term(-m.m_pl, "z", 2),
        Term(-1.0, "wire_spring"),
        Term(-ea_tau, "delta_over_L", 1),
        Term(-ea_tau, "delta_dL"),
    )


def _bearing(axis: str, suffix: str, m: WinchModel) -> tuple[Term, ...]:
    # m_s a + D v + Σ F_j (cos|sin) − F_e (+ m_s g for y) = F_u (cos|sin) θ  (C20/C21, C38/C39);
    # the healthy bearing: F_u = F_u0 (fe6, fe15), defect depth h_def0 (fe5, fe14)
    force = m.F_ex if axis == "x" else m.F_ey - m.m_s * m.g
    return (
        Term(m.m_s, axis + suffix, 2),
        Term(m.D_bearing, axis + suffix, 1),
        Term(1.0, "F" + axis + suffix),
        Term(-force, "one"),
    )


_TERMS: dict[str, Callable[[WinchModel], tuple[Term, ...]]] = {
    "r7": _r7,
    "r8": _r8,
    "r9": _r9,
    "r11": _r11,
    "r12": _r12,
    "r30": _r30,
    "r33": _r33,
    "r20": lambda m: _bearing("x", "1", m),
    "r21": lambda m: _bearing("y", "1", m),
    "r38": lambda m: _bearing("x", "2", m),
    "r39": lambda m: _bearing("y", "2", m),
}

# Constraint sets: the MSO sets of the structural model (pywinch/structure/model.py, the
# measurement constraints m1..m13 of pywinch/structure/sensors.py) the computations realise;
# tests/test_structure_design.py checks each is an MSO, reads exactly these measurements, needs
# the derivatives the structure says and has the design's fault signature.
_STATOR_I_A = frozenset({"C1", "C5", "m1", "m2", "m3", "m4"})  # v_α, i_α from v_abc, i_a
_STATOR_I_BC = frozenset({"C2", "C6", "C7", "m2", "m3", "m5", "m6"})  # v_β, i_β from v_bc, i_bc
_SPEED = frozenset({"C16", "d3", "fe1", "m8"})  # ω_e from θ_r; R_s = R_s0 (+ f1)
_TORQUE = frozenset({"C5", "C6", "C10", "C14", "C15", "m4", "m5", "m8"})  # T_em(i_a, i_b, θ_r)
_ROTOR = _TORQUE | {"C11", "C28", "d3", "d4"}  # T_em − b ω_m − J_r ω̇_m = r_p F_SD
_DRUM = frozenset(  # J_wd α_d + μ_wh ω_d − r_d m_pl (g − z̈) = r_wh F_SD
    {"C24", "C30", "C33", "C34", "d9", "d10", "d11", "d12", "m7", "m11"}
)
_MESH = frozenset({"C29", "d3", "d9", "m7", "m8"})  # F_SD = C_k Δ + c_mesh Δ̇
# bearing 1 (2): shaft angle, cage, unbalance and defect fault equations, both probes
_BEARING1 = frozenset({"C17", "C18", "fe5", "fe6", "m8", "m9", "m10"})
_BEARING2 = frozenset({"C35", "C36", "fe14", "fe15", "m7", "m12", "m13"})
_I_ALL = ("i_a", "i_b", "i_c")

GENERATORS: dict[str, ResidualGenerator] = {
    g.name: g
    for g in (
        ResidualGenerator(
            "r7",
            "phase currents sum to zero",
            "A",
            frozenset({"C5", "C6", "C7", "m4", "m5", "m6"}),
            _I_ALL,
            0.002,
            "i_a + i_b + i_c = 0",
        ),
        ResidualGenerator(
            "r8",
            "stator α-axis voltage balance",
            "V",
            # the minimal (MSO) set: C8 with d1, fe1; its ω_e ψ_β from C15, C16, d3 (what
            # the derivative of ψ_R cos n_pθ_r computes); C14 would add ψ_α, no redundancy
            _STATOR_I_A | _SPEED | {"C8", "C15", "d1"},
            ("v_a", "v_b", "v_c", "i_a", "theta_r"),
            0.005,
            "d/dt(L_s i_α + ψ_R cos n_pθ_r) − (v_α − R_s i_α) = 0, i_α = 3/2 i_a",
        ),
        ResidualGenerator(
            "r9",
            "stator β-axis voltage balance",
            "V",
            # the MSO set: C9 with d2, fe1; its ω_e ψ_α from C14, C16, d3 (the derivative
            # of ψ_R sin n_pθ_r); i_β from i_b, i_c (C6, C7)
            _STATOR_I_BC | _SPEED | {"C9", "C14", "d2"},
            ("v_b", "v_c", "i_b", "i_c", "theta_r"),
            0.005,
            "d/dt(L_s i_β + ψ_R sin n_pθ_r) − (v_β − R_s i_β) = 0, i_β = (√3/2)(i_b − i_c)",
        ),
        ResidualGenerator(
            "r11",
            "rotor and drum torque balance across the gear",
            "N·m",
            _ROTOR | _DRUM,
            ("i_a", "i_b", "theta_r", "theta_d", "z_pl"),
            0.03,
            "(r_wh/r_p)(T_em − b ω_m − J_r ω̇_m) − (J_wd ω̇_d + μ_wh ω_d − r_d m_pl (g − z̈)) = 0",
        ),
        ResidualGenerator(
            "r12",
            "mesh force: rotor balance against the compliant mesh",
            "N",
            _ROTOR | _MESH,
            ("i_a", "i_b", "theta_r", "theta_d"),
            0.03,
            "(T_em − b ω_m − J_r ω̇_m)/r_p − C_k Δ − c_mesh Δ̇ = 0, Δ = r_p θ_r − r_wh θ_d",
        ),
        ResidualGenerator(
            "r30",
            "mesh force: drum balance against the compliant mesh",
            "N",
            _DRUM | _MESH,
            ("theta_r", "theta_d", "z_pl"),
            0.03,
            "(J_wd ω̇_d + μ_wh ω_d − r_d m_pl (g − z̈))/r_wh − C_k Δ − c_mesh Δ̇ = 0",
        ),
        ResidualGenerator(
            "r33",
            "payload against the wire's stiffness and damping",
            "N",
            frozenset(
                {"C25", "C26", "C27", "C31", "C32", "C33", "C34", "d9", "d11", "d12", "m7", "m11"}
            ),
            ("theta_d", "z_pl"),
            0.03,
            "m_pl (g − z̈) − k_w δ_w − b_w δ̇_w = 0, "
            "k_w = E_w A_w/(L_0 + r_d θ_d), δ_w = z − L_0 − r_d θ_d",
        ),
        ResidualGenerator(
            "r20",
            "bearing 1 inner race, x",
            "N",
            _BEARING1 | {"C20", "C22", "d5", "d6"},  # Fc_x1 (C22) needs x_inn and y_inn
            ("x_inn", "y_inn", "theta_r"),
            0.005,
            "m_s ẍ + D ẋ + Σ C_eq δ_j^1.5 cos θ_j − F_ex = 0 (healthy: F_u = 0, no defect)",
        ),
        ResidualGenerator(
            "r21",
            "bearing 1 inner race, y",
            "N",
            _BEARING1 | {"C21", "C23", "d7", "d8"},
            ("x_inn", "y_inn", "theta_r"),
            0.005,
            "m_s ÿ + D ẏ + Σ C_eq δ_j^1.5 sin θ_j − F_ey + m_s g = 0",
        ),
        ResidualGenerator(
            "r38",
            "bearing 2 inner race, x",
            "N",
            _BEARING2 | {"C38", "C40", "d13", "d14"},
            ("x_inn2", "y_inn2", "theta_d"),
            0.005,
            "as r20 for bearing 2, cage driven by θ_d",
        ),
        ResidualGenerator(
            "r39",
            "bearing 2 inner race, y",
            "N",
            _BEARING2 | {"C39", "C41", "d15", "d16"},
            ("x_inn2", "y_inn2", "theta_d"),
            0.005,
            "as r21 for bearing 2",
        ),
    )
}


@dataclass(frozen=True, eq=False)  # arrays: compared by identity
class ResidualBlock:
    """The residual stage's output for a run of samples.

    ``values`` has every residual of the stage (NaN where suspended); ``bad`` marks the
    samples a decision must not use (a measurement FILLED or LOST, or suspended).
    ``restarted``: residuals whose filters restarted at the run's first sample (they need a
    warm-up before they decide again); ``resumed``: those of them back from a suspension
    (their measurements are back: the decisions start over).
    """

    time: FloatArray
    values: Mapping[str, FloatArray]
    bad: Mapping[str, BoolArray]
    suspended: frozenset[str]
    restarted: frozenset[str] = frozenset()
    resumed: frozenset[str] = frozenset()

    def __len__(self) -> int:
        return len(self.time)


class ResidualStage:
    """Measurements → residuals: algebraic signals, the filter bank, suspension.

    A residual is suspended while a stream it reads is LOST; when its streams are back its
    filters restart. A new payload mass (from the drive's status) is applied at the sample
    it was reported for; the residuals that use the mass restart their filters then, since
    they filter m_pl (g − z̈) with the mass as a coefficient, which a step of the mass does
    not commute with.
    """

    def __init__(
        self,
        residuals: Sequence[str],
        model: WinchModel,
        dt: float,
        measurement_stream: Mapping[str, str],
    ) -> None:
        """``residuals``: generator names (GENERATORS), in design order;
        ``measurement_stream``: the sensor message of every measurement."""
        self.names = list(residuals)
        self.model = model
        self.dt = dt
        self.bank = ResidualBank([GENERATORS[r] for r in self.names], model, dt)
        # The sensor messages each residual reads (its quality and LOST status come from them).
        self.streams_of = {
            r: frozenset(measurement_stream[m] for m in GENERATORS[r].measurements)
            for r in self.names
        }
        self.suspended: frozenset[str] = frozenset()
        self.next_index = 0  # index of the next sample the stage runs
        self._last: dict[str, float] = {}  # last sample of the previous run
        self._mass_events: list[tuple[int, float]] = []  # (first sample index, payload mass)
        self._mass_users = [r for r in self.names if "z_pl" in GENERATORS[r].measurements]
        self._restart_all = False

    def restart_all(self) -> None:
        """A segment boundary (integrity.py): from the next run on every residual's filters
        restart and its decisions start over, as after a suspension."""
        self._restart_all = True

    def settling_time(self, residual: str) -> float:
        """Seconds a residual's filters take to settle after a restart: a triple pole's
        response decays as (t/τ)² e^{−t/τ}, 4e-7 of the start-up mismatch after 20 τ."""
        return 20.0 * GENERATORS[residual].tau

    def schedule_mass(self, index: int, mass: float) -> None:
        """The payload mass the drive reports, from sample ``index`` on (ignored if it is
        not positive or is the mass already in use or scheduled)."""
        current = self._mass_events[-1][1] if self._mass_events else self.model.m_pl
        if mass > 0 and abs(mass - current) > 1e-9:
            self._mass_events.append((index, mass))

    def mass_cuts(self, n: int) -> list[int]:
        """Offsets within the next ``n`` samples at which the mass changes (a run fed to
        ``run`` must start at each: the caller splits its blocks there)."""
        first = self.next_index
        return [i - first for i, _ in self._mass_events if first < i < first + n]

    def _apply_mass(self) -> frozenset[str]:
        restarted: set[str] = set()
        while self._mass_events and self._mass_events[0][0] <= self.next_index:
            _, mass = self._mass_events.pop(0)
            self.model = replace(self.model, m_pl=mass)
            self.bank.set_model(self.model)
            self.bank.reset(self._mass_users)
            restarted.update(self._mass_users)
        return frozenset(restarted)

    def run(
        self, part: Block, meas: Mapping[str, FloatArray], quality: SampleQuality
    ) -> ResidualBlock:
        """Residuals of a run of samples over which every stream is LOST throughout or
        nowhere (``quality``: its summary, from ``StreamStatus``)."""
        restarted = self._apply_mass()
        n = len(part)
        self.next_index += n
        lost = quality.lost
        newly = frozenset(r for r in self.names if self.streams_of[r] & lost)
        resumed = self.suspended - newly
        if self._restart_all:
            self._restart_all = False
            self._last.clear()
            resumed = frozenset(self.names) - newly
        if resumed:  # measurements back: restart filters
            self.bank.reset(sorted(resumed))
        self.suspended = newly
        active = [r for r in self.names if r not in newly]
        wanted = self.bank.signals(active)
        signals = algebraic_signals(meas, self.model, self._last, wanted, self.dt)
        res = self.bank.compute(signals, active)
        filled = quality.filled
        values: dict[str, FloatArray] = {}
        bad: dict[str, BoolArray] = {}
        clean = np.zeros(n, dtype=bool)  # shared, never written to
        for r in self.names:
            if r in res:
                b = clean
                for stream in self.streams_of[r]:
                    if stream in filled:
                        b = b | filled[stream]
                values[r] = res[r]
                bad[r] = b
            else:
                values[r] = np.full(n, np.nan)
                bad[r] = np.ones(n, dtype=bool)
        return ResidualBlock(part.time, values, bad, newly, restarted | resumed, resumed)
