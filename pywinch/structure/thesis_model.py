"""The thesis's OWN structural model, rebuilt as chapter 4 writes it (not pywinch's).

:mod:`pywinch.structure.model` is pywinch's *resolved* model: C12 dropped, C28 replaced,
C18/C36 taking the cage angle from the inner-race angle, the ball vectors folded, the
electrical/mechanical angles separated, and more (docs/structure.md section 2). Statements
about the thesis's structure must not be made in that model. This module declares the
model of thesis section 4.3 itself: the 70 constraints C1..C41, d1..d16, m1..m13 in the 59
unknowns of eq. 4.2, with the thesis's own variables (the electrical speed omega_r in d3,
C8, C9, C12, C29; lumped ball quantities theta_i, delta_i, F_i as eq. 4.2 counts them;
the rigid gear C12; C28 as printed), and only the corrections in :data:`TRANSCRIPTION_FIXES`
-- each one a misprint or an omitted line, none a modelling change.

Faults are not written in the thesis's constraints; they are placed where table 2.4's
variable appears (:data:`FAULT_PLACEMENT`). Three faults change a parameter that appears in
two constraints (f1 R_s in C8, C9; f6 F_u in C20, C21; f15 F_u2 in C38, C39): each becomes
an unknown signal plus one fault equation (``fe1: R_s = R_s0 + f1``, ...), the convention
pywinch's model uses, so the two models are compared like for like. This is needed, not a
choice of taste: the toolbox's ``DetectabilityAnalysis`` fails on a fault column with two
entries (numpy broadcast error, measured with faultdiagnosistoolbox 0.12.5). It adds three
constraints and three unknowns, so the redundancy stays the thesis's.

:func:`winch_model_with_thesis_cage` is pywinch's resolved model with one change, C18/C36
as the thesis writes them (the cage angle from theta_r / theta_d instead of theta_inn /
theta_inn2), to measure what that change alone does.

Pure Python: importing this module does not import the toolbox.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace

from pywinch.structure.model import Constraint, ConstraintTokens, constraint_tokens
from pywinch.structure.thesis import THESIS_RESIDUALS
from pywinch.structure.winch import StructuralModel, winch_model

__all__ = [
    "FAULT_PLACEMENT",
    "THESIS_CONSTRAINTS",
    "THESIS_KNOWN",
    "THESIS_UNKNOWNS",
    "TRANSCRIPTION_FIXES",
    "ThesisConstraint",
    "TranscriptionFix",
    "thesis_model",
    "thesis_residual_set",
    "winch_model_with_thesis_cage",
]


@dataclass(frozen=True)
class TranscriptionFix:
    """A correction of a misprint or an omission in the thesis's chapter 4 text."""

    where: str  # the constraint(s) or equation
    printed: str  # what the thesis prints
    read_as: str  # what the rebuild declares
    why: str  # the evidence in the thesis that it is a misprint


TRANSCRIPTION_FIXES: tuple[TranscriptionFix, ...] = (
    TranscriptionFix(
        "m12, m13",
        "y_x_inn1 = x_inn1, y_y_inn1 = y_inn1",
        "y_x_inn2 = x_inn2, y_y_inn2 = y_inn2",
        "eq. 4.1 lists x_inn2m, y_inn2m; x_inn1/y_inn1 exist nowhere else (m9, m10 already "
        "measure bearing 1); the parity relations of r38/r39 read m12(X_inn2), m13(Y_inn2)",
    ),
    TranscriptionFix(
        "d13..d16",
        "listed in zeta = {d1..d16} and used, never written",
        "d13: dx_inn2 = d/dt x_inn2, d14: ddx_inn2 = d/dt dx_inn2, d15, d16 likewise for y",
        "the parity relations of r38/r39 use d13(m12), d14(d13(..)), d15(m13), d16(..); "
        "eq. 4.2 lists the derivatives of x_inn2, y_inn2",
    ),
    TranscriptionFix(
        "C8, C9",
        "L_s i_alpha = ..., L_s i_beta = ... (no derivative)",
        "L_s di_alpha = ..., L_s di_beta = ... (di_alpha, di_beta of d1, d2)",
        "eq. 3.10 is a differential equation, d1/d2 define the derivatives, the parity "
        "relations of r8/r9 use d1(C5(m4)) and d2(..) inside C8/C9, and r8 has di_am/dt",
    ),
    TranscriptionFix(
        "C36, C37",
        "theta_cage (the name C18/C19 use for bearing 1)",
        "theta_dcage",
        "eq. 4.2 lists theta_dcage, otherwise unused, and counts it among the 59 unknowns; "
        "read literally C18 and C36 together would tie theta_r to theta_d through bearing "
        "1's cage (a second rigid gear besides C12)",
    ),
    TranscriptionFix(
        "d10",
        "d omega_d/dt = alpha_d",
        "d omega_d/dt = ddtheta_d",
        "eq. 4.2 lists theta_d'' and no alpha_d; C24 and C30 use theta_d''",
    ),
    TranscriptionFix(
        "C24, C28, C30",
        "T_DL (eq. 4.2 lists F_DL)",
        "T_DL, one unknown",
        "eq. 4.2 has F_DL and no T_DL; the constraints all use T_DL",
    ),
    TranscriptionFix(
        "C25, C31, C32",
        "k_w (eq. 4.2 lists K_w)",
        "k_w, one unknown",
        "spelling only",
    ),
    TranscriptionFix(
        "C38, C39",
        "F_u (bearing 1's unbalance)",
        "F_u2",
        "table 2.4 gives bearing 2 its own unbalance F_u2 (f15), Figure 4.8 its own column",
    ),
)


@dataclass(frozen=True)
class ThesisConstraint:
    """One constraint of the thesis's model as chapter 4 prints it (after the fixes).

    ``equation`` is the relation in this module's variable names (ASCII for the thesis's
    symbols, e.g. ``omega_r`` for its omega_r, ``ddtheta_d`` for theta_d''); a parametric
    fault of two constraints is written ``(R_s0 + f1)``. ``thesis`` cites the chapter-3
    equation the constraint implements; ``fix`` names the transcription fix applied, if any.
    """

    name: str
    component: str
    equation: str
    thesis: str
    fix: str = ""

    @property
    def is_differential(self) -> bool:
        """d1..d16: ``derivative = d/dt state``."""
        return "d/dt" in self.equation


# The 59 unknowns of eq. 4.2 (with F_DL written T_DL, K_w written k_w, theta_d'' ddtheta_d).
THESIS_UNKNOWNS: tuple[str, ...] = (
    # PMSM
    *("v_a", "v_b", "v_c", "v_alpha", "v_beta", "i_a", "i_b", "i_c", "i_alpha", "i_beta"),
    *("v_s", "i_s", "psi_s", "psi_alpha", "psi_beta", "theta_r", "T_em", "T_Lm"),
    *("di_alpha", "di_beta", "omega_r", "omega_m", "domega_m"),
    # bearing 1
    *("theta_cage", "theta_inn", "theta_i", "x_inn", "y_inn", "dx_inn", "dy_inn"),
    *("ddx_inn", "ddy_inn", "F_i", "delta_i"),
    # drum shaft and bearing 2
    *("theta_d", "omega_d", "theta_dcage", "theta_inn2", "theta_i2", "x_inn2", "y_inn2"),
    *("dx_inn2", "dy_inn2", "ddx_inn2", "ddy_inn2", "F_i2", "delta_i2"),
    # drum, gear, wire, payload
    *("ddtheta_d", "F_w", "F_SD", "T_DL", "x_pl", "v_pl", "a_pl", "delta_w", "ddelta_w"),
    *("k_w", "b_w", "z_pl"),
)

# The 13 measurements of eq. 4.1, as known variables y_<quantity>.
THESIS_KNOWN: tuple[str, ...] = tuple(
    f"y_{q}"
    for q in (
        *("v_a", "v_b", "v_c", "i_a", "i_b", "i_c", "theta_d", "theta_r", "x_inn", "y_inn"),
        *("z_pl", "x_inn2", "y_inn2"),
    )
)

# Parameters the thesis calls known (section 4.3) and the ones it calls "unknown parameters
# related to system faults" but its residuals use as known (b, F_u, F_ex, F_ey, mu).
_PARAMETERS = frozenset(
    {
        *("L_s", "R_s0", "p", "J", "b", "n", "psi_R", "D_inn", "D_c", "n_b", "k", "m", "D"),
        *("C_eq", "F_ex", "F_ey", "F_u0", "F_u20", "delta_h", "r_d", "J_d", "r_wh", "r_p"),
        *("C_k", "mu_friction", "J_wh", "E_w", "A_w", "L_0", "delta_0", "m_pl", "g"),
        "x_pl_init",
    }
)
_FUNCTIONS = frozenset({"j", "cos", "sin", "sqrt", "pi", "sum"})
_FAULTS = tuple(f"f{i}" for i in range(1, 16))

# Table 2.4's variable of each fault and where the thesis's constraints contain it.
FAULT_PLACEMENT: dict[str, tuple[str, str]] = {
    "f1": ("R_s", "C8, C9 (eq. 3.10)"),
    "f2": ("b_friction", "C11 (eq. 3.7)"),
    "f3": ("i_am", "m4"),
    "f4": ("theta_r", "m8"),
    "f5": ("Db_out", "C22: the deformation, eq. 4.8 delta_j = delta + Db_out delta_h"),
    "f6": ("F_u", "C20, C21 (eq. 3.25, 3.26)"),
    "f7": ("X_inn", "m9"),
    "f8": ("C_k", "C29 (eq. 3.30)"),
    "f9": ("mu_wh", "C30 (eq. 3.28, mu_friction)"),
    "f10": ("theta_d", "m7"),
    "f11": ("A_w", "C31 (eq. 3.36)"),
    "f12": ("Z_pl", "m11"),
    "f13": ("Y_inn2", "m13"),
    "f14": ("Db_out2", "C40: the deformation, eq. 4.8 for bearing 2"),
    "f15": ("F_u2", "C38, C39"),
}

# Parametric faults in two constraints: written (nominal + fault) in both; with fault
# equations the term becomes an unknown signal with the equation "signal = nominal + fault".
_SHARED_FAULTS: dict[str, tuple[str, str, str]] = {  # fault: (term, unknown, bearing)
    "f1": ("(R_s0 + f1)", "R_s", "PMSM"),
    "f6": ("(F_u0 + f6)", "F_u", "bearing 1"),
    "f15": ("(F_u20 + f15)", "F_u2", "bearing 2"),
}


def _c(name: str, component: str, equation: str, thesis: str, fix: str = "") -> ThesisConstraint:
    return ThesisConstraint(name, component, equation, thesis, fix)


THESIS_CONSTRAINTS: tuple[ThesisConstraint, ...] = (
    # ------------------------------------------------ PMSM: C1..C11, C13..C16 (eq. 3.3-3.13)
    _c("C1", "PMSM", "v_alpha = v_a - v_b/2 - v_c/2", "eq. 3.3"),
    _c("C2", "PMSM", "v_beta = sqrt(3)/2*v_b - sqrt(3)/2*v_c", "eq. 3.3"),
    _c("C3", "PMSM", "v_s = v_alpha + j*v_beta", "eq. 3.2"),
    _c("C4", "PMSM", "i_s = i_alpha + j*i_beta", "eq. 3.2"),
    _c("C5", "PMSM", "i_a = 2/3*i_alpha", "eq. 3.4"),
    _c("C6", "PMSM", "i_b = -1/3*i_alpha + 1/sqrt(3)*i_beta", "eq. 3.4"),
    _c("C7", "PMSM", "i_c = -1/3*i_alpha - 1/sqrt(3)*i_beta", "eq. 3.4"),
    _c(
        "C8",
        "PMSM",
        "L_s*di_alpha = v_alpha - (R_s0 + f1)*i_alpha + psi_beta*omega_r",
        "eq. 3.10",
        "C8, C9",
    ),
    _c(
        "C9",
        "PMSM",
        "L_s*di_beta = v_beta - (R_s0 + f1)*i_beta - psi_alpha*omega_r",
        "eq. 3.10",
        "C8, C9",
    ),
    _c("C10", "PMSM", "T_em = p/3*(i_beta*psi_alpha - i_alpha*psi_beta)", "eq. 3.13"),
    _c("C11", "PMSM", "domega_m = 1/J*(T_em - (b + f2)*omega_m - T_Lm)", "eq. 3.7"),
    _c("C12", "gearbox", "omega_d = omega_r/n", "rigid gear ratio (section 3.4)"),
    _c("C13", "PMSM", "psi_s = psi_R*(cos(theta_r) + j*sin(theta_r))", "eq. 3.11"),
    _c("C14", "PMSM", "psi_alpha = j*psi_R*cos(theta_r)", "eq. 3.11"),
    _c("C15", "PMSM", "psi_beta = psi_R*sin(theta_r)", "eq. 3.11"),
    _c("C16", "PMSM", "omega_r = p/2*omega_m", "eq. 3.8"),
    # ------------------------------------------------ bearing 1: C17..C23 (eq. 3.14-3.26)
    _c("C17", "bearing 1", "theta_inn = theta_r", "section 3.3"),
    _c("C18", "bearing 1", "theta_cage = D_inn/D_c*theta_r/2", "eq. 3.15 (C18 form)"),
    _c("C19", "bearing 1", "theta_i = theta_cage + 2*pi/n_b*k", "eq. 3.16"),
    _c(
        "C20",
        "bearing 1",
        "m*ddx_inn = F_ex + (F_u0 + f6)*cos(theta_inn) - D*dx_inn - sum(F_i*cos(theta_i))",
        "eq. 3.25",
    ),
    _c(
        "C21",
        "bearing 1",
        "m*ddy_inn = F_ey + (F_u0 + f6)*sin(theta_inn) - D*dy_inn - sum(F_i*sin(theta_i))",
        "eq. 3.26",
    ),
    _c(
        "C22",
        "bearing 1",
        "delta_i = x_inn*cos(theta_i) + y_inn*sin(theta_i) + f5*delta_h",
        "eq. 3.17, with the defect of eq. 4.8",
    ),
    _c("C23", "bearing 1", "F_i = C_eq*delta_i**1.5", "eq. 3.18"),
    # ------------------------------------------------ drum, gear, wire, payload: C24..C34
    _c("C24", "drum", "T_DL = F_w*r_d - J_d*ddtheta_d", "eq. 3.32", "C24, C28, C30"),
    _c("C25", "wire", "F_w = delta_w*k_w + ddelta_w*b_w", "eq. 3.33", "C25, C31, C32"),
    _c("C26", "wire", "delta_w = -x_pl - theta_d*r_d + delta_0", "eq. 3.34"),
    _c("C27", "wire", "ddelta_w = -v_pl - omega_d*r_d", "eq. 3.35"),
    _c("C28", "gearbox", "T_Lm = (T_DL + F_SD*r_wh)/n", "C28 as printed", "C24, C28, C30"),
    _c(
        "C29",
        "gearbox",
        "F_SD = (C_k + f8)*(theta_r*r_p - theta_d*r_wh) "
        "+ 0.1*(C_k + f8)*(omega_r*r_p - omega_d*r_wh)",
        "eq. 3.30",
    ),
    _c(
        "C30",
        "gearbox",
        "J_wh*ddtheta_d = F_SD*r_wh - (mu_friction + f9)*omega_d + T_DL",
        "eq. 3.28",
        "C24, C28, C30",
    ),
    _c("C31", "wire", "k_w = E_w*(A_w + f11)/(theta_d*r_d + L_0)", "eq. 3.36", "C25, C31, C32"),
    _c("C32", "wire", "b_w = 0.1*k_w", "eq. 3.37", "C25, C31, C32"),
    _c("C33", "payload", "m_pl*a_pl = F_w - m_pl*g", "eq. 3.38"),
    _c("C34", "payload", "x_pl - x_pl_init = z_pl", "depth sensor (section 3.5)"),
    # ------------------------------------------------ bearing 2: C35..C41
    _c("C35", "bearing 2", "theta_inn2 = theta_d", "section 3.3"),
    _c("C36", "bearing 2", "theta_dcage = D_inn/D_c*theta_d/2", "eq. 3.15", "C36, C37"),
    _c("C37", "bearing 2", "theta_i2 = theta_dcage + 2*pi/n_b*k", "eq. 3.16", "C36, C37"),
    _c(
        "C38",
        "bearing 2",
        "m*ddx_inn2 = F_ex + (F_u20 + f15)*cos(theta_inn2) - D*dx_inn2 - sum(F_i2*cos(theta_i2))",
        "eq. 3.25",
        "C38, C39",
    ),
    _c(
        "C39",
        "bearing 2",
        "m*ddy_inn2 = F_ey + (F_u20 + f15)*sin(theta_inn2) - D*dy_inn2 - sum(F_i2*sin(theta_i2))",
        "eq. 3.26",
        "C38, C39",
    ),
    _c(
        "C40",
        "bearing 2",
        "delta_i2 = x_inn2*cos(theta_i2) + y_inn2*sin(theta_i2) + f14*delta_h",
        "eq. 3.17, with the defect of eq. 4.8",
    ),
    _c("C41", "bearing 2", "F_i2 = C_eq*delta_i2**1.5", "eq. 3.18"),
    # ------------------------------------------------ d1..d16
    _c("d1", "PMSM", "di_alpha = d/dt i_alpha", "d1"),
    _c("d2", "PMSM", "di_beta = d/dt i_beta", "d2"),
    _c("d3", "PMSM", "omega_r = d/dt theta_r", "d3"),
    _c("d4", "PMSM", "domega_m = d/dt omega_m", "d4"),
    _c("d5", "bearing 1", "dx_inn = d/dt x_inn", "d5"),
    _c("d6", "bearing 1", "ddx_inn = d/dt dx_inn", "d6"),
    _c("d7", "bearing 1", "dy_inn = d/dt y_inn", "d7"),
    _c("d8", "bearing 1", "ddy_inn = d/dt dy_inn", "d8"),
    _c("d9", "drum", "omega_d = d/dt theta_d", "d9"),
    _c("d10", "drum", "ddtheta_d = d/dt omega_d", "d10", "d10"),
    _c("d11", "payload", "v_pl = d/dt x_pl", "d11"),
    _c("d12", "payload", "a_pl = d/dt v_pl", "d12"),
    _c("d13", "bearing 2", "dx_inn2 = d/dt x_inn2", "d13", "d13..d16"),
    _c("d14", "bearing 2", "ddx_inn2 = d/dt dx_inn2", "d14", "d13..d16"),
    _c("d15", "bearing 2", "dy_inn2 = d/dt y_inn2", "d15", "d13..d16"),
    _c("d16", "bearing 2", "ddy_inn2 = d/dt dy_inn2", "d16", "d13..d16"),
    # ------------------------------------------------ m1..m13 (eq. 4.1)
    _c("m1", "sensors", "y_v_a = v_a", "m1"),
    _c("m2", "sensors", "y_v_b = v_b", "m2"),
    _c("m3", "sensors", "y_v_c = v_c", "m3"),
    _c("m4", "sensors", "y_i_a = i_a + f3", "m4"),
    _c("m5", "sensors", "y_i_b = i_b", "m5"),
    _c("m6", "sensors", "y_i_c = i_c", "m6"),
    _c("m7", "sensors", "y_theta_d = theta_d + f10", "m7"),
    _c("m8", "sensors", "y_theta_r = theta_r + f4", "m8"),
    _c("m9", "sensors", "y_x_inn = x_inn + f7", "m9"),
    _c("m10", "sensors", "y_y_inn = y_inn", "m10"),
    _c("m11", "sensors", "y_z_pl = z_pl + f12", "m11"),
    _c("m12", "sensors", "y_x_inn2 = x_inn2", "m12", "m12, m13"),
    _c("m13", "sensors", "y_y_inn2 = y_inn2 + f13", "m13", "m12, m13"),
)

_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _tokens(equation: str, unknowns: frozenset[str]) -> ConstraintTokens:
    """Unknowns, known variables, faults and other identifiers of a thesis equation."""
    found: dict[str, None] = dict.fromkeys(_TOKEN.findall(equation.replace("d/dt", " ")))
    roles: dict[str, list[str]] = {"x": [], "z": [], "f": [], "other": []}
    for token in found:
        if token in unknowns:
            roles["x"].append(token)
        elif token in THESIS_KNOWN:
            roles["z"].append(token)
        elif token in _FAULTS:
            roles["f"].append(token)
        elif token in _PARAMETERS or token in _FUNCTIONS:
            roles["other"].append(token)
        else:
            raise ValueError(f"{equation!r}: unknown identifier {token!r}")
    return ConstraintTokens(
        tuple(roles["x"]), tuple(roles["z"]), tuple(roles["f"]), tuple(roles["other"])
    )


def _as_constraint(c: ThesisConstraint, equation: str) -> Constraint:
    if c.is_differential:
        derivative, state = (s.strip() for s in equation.split("= d/dt"))
        return Constraint(
            c.name,
            "differential",
            c.component,
            equation,
            c.thesis,
            c.fix,
            derivative=derivative,
            state=state,
        )
    if c.name.startswith("m"):
        return Constraint(c.name, "measurement", c.component, equation, c.thesis, c.fix)
    return Constraint(c.name, "algebraic", c.component, equation, c.thesis, c.fix)


def thesis_model() -> StructuralModel:
    """The thesis's own structural model (section 4.3), as a :class:`StructuralModel`.

    The 70 constraints C1..C41, d1..d16, m1..m13 in the 59 unknowns of eq. 4.2 and the 13
    known variables of eq. 4.1, plus the fault equations fe1, fe6, fe15 with their unknown
    signals R_s, F_u, F_u2 (73 constraints, 62 unknowns, the thesis's redundancy).
    :class:`~pywinch.structure.analysis.StructuralAnalysis` takes it like pywinch's model.
    """
    extra = tuple(u for _, u, _ in _SHARED_FAULTS.values())
    unknowns = frozenset(THESIS_UNKNOWNS + extra)
    constraints: list[Constraint] = []
    for c in THESIS_CONSTRAINTS:
        equation = c.equation
        for term, unknown, _ in _SHARED_FAULTS.values():
            equation = equation.replace(term, unknown)
        constraints.append(_as_constraint(c, equation))
    for fault, (term, unknown, component) in _SHARED_FAULTS.items():
        nominal = term.strip("()").split(" + ")[0]
        constraints.append(
            Constraint(
                f"fe{fault[1:]}",
                "fault",
                component,
                f"{unknown} = {nominal} + {fault}",
                f"{fault} (table 2.4) enters {FAULT_PLACEMENT[fault][1]}",
            )
        )
    incidence = tuple(_tokens(c.equation, unknowns) for c in constraints)
    used = {u for t in incidence for u in t.unknowns}
    if used != unknowns:
        raise ValueError(f"unknowns in no constraint: {sorted(unknowns - used)}")
    present = {f for t in incidence for f in t.faults}
    return StructuralModel(
        name="thesis section 4.3",
        constraints=tuple(constraints),
        incidence=incidence,
        unknowns=tuple(u for u in (*THESIS_UNKNOWNS, *extra)),
        known=THESIS_KNOWN,
        faults=tuple(f for f in _FAULTS if f in present),
        sensors=(),
    )


def thesis_residual_set(name: str) -> tuple[str, ...]:
    """The constraints of the thesis's residual ``name`` in :func:`thesis_model`.

    Its parity relation's constraints (:data:`~pywinch.structure.thesis.THESIS_RESIDUALS`,
    in the thesis's own names: C12, C19, C28 ... as printed), plus the fault equation of a
    two-constraint fault the set uses (fe1 with C8/C9, fe6 with C20/C21, fe15 with
    C38/C39): the set computes that signal from its nominal value, as the thesis's
    residual uses the parameter.
    """
    constraints = THESIS_RESIDUALS[name]
    users = {"fe1": ("C8", "C9"), "fe6": ("C20", "C21"), "fe15": ("C38", "C39")}
    added = tuple(fe for fe, cs in users.items() if any(c in constraints for c in cs))
    return constraints + added


def winch_model_with_thesis_cage() -> StructuralModel:
    """pywinch's resolved model (default sensors) with C18/C36 as the thesis writes them.

    The only change: the cage angle is taken from the shaft encoders' angles, theta_r
    (C18) and theta_d (C36), instead of the inner-race angles theta_inn and theta_inn2.
    Numerically the same signal (C17, C35 make them equal); structurally C18/C36 no longer
    go through C17/C35.
    """
    base = winch_model()
    swap = {
        "C18": ("theta_inn", "theta_r"),
        "C36": ("theta_inn2", "theta_d"),
    }
    known = frozenset(base.known)
    constraints: list[Constraint] = []
    incidence: list[ConstraintTokens] = []
    for c, t in zip(base.constraints, base.incidence, strict=True):
        if c.name in swap:
            old, new = swap[c.name]
            c = replace(
                c,
                equation=re.sub(rf"\b{old}\b", new, c.equation),
                note=f"as the thesis: the cage angle from {new}",
            )
            t = constraint_tokens(c, known)
        constraints.append(c)
        incidence.append(t)
    return replace(
        base,
        name="winch (C18/C36 as in the thesis)",
        constraints=tuple(constraints),
        incidence=tuple(incidence),
    )
