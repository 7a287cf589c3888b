"""The thesis's own structural analysis, as data, and how our declaration departs from it.

Two models: the thesis's own (rebuilt in :mod:`pywinch.structure.thesis_model`, section 4.3
as printed) and pywinch's resolved model (:mod:`pywinch.structure.model`). The residual
sets and Figure 4.8 here are the thesis's, in its own constraint names; :func:`translate`
carries a set into pywinch's resolved model, so what is computed on a translated set is a
statement about pywinch's model, not about the thesis's.

- :data:`RESOLUTIONS`: every inconsistency of thesis chapter 3/4 the declaration resolves.
- :data:`THESIS_RESIDUALS`: the constraint sets of its eleven residuals, read from its
  parity relations (the backtracking expressions in section 4.3; its dependency matrix is
  garbled: from the third block on the columns are shifted, e.g. r33 would contain bearing
  2's C36..C41 and r21 m7, m11).
- :data:`FIGURE_4_8`: the residual-to-fault table of its Figure 4.8.
- :func:`translate`: a thesis constraint set in our model's constraint names.

Pure Python (no toolbox).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FIGURE_4_8", "RESOLUTIONS", "THESIS_RESIDUALS", "Resolution", "translate"]


@dataclass(frozen=True)
class Resolution:
    """One resolved thesis inconsistency."""

    topic: str
    thesis: str  # where in the thesis
    resolution: str


RESOLUTIONS: tuple[Resolution, ...] = (
    Resolution(
        "Cage angles of the two bearings",
        "C18 and C36 both define theta_cage (and eq. 4.2 lists theta_dcage, never used)",
        "theta_cage1 (bearing 1) and theta_cage2 (bearing 2); "
        "likewise F_u/F_u2, F_ex/F_ex2, C_eq/C_eq2, m_s/m_s2, D/D2 per bearing",
    ),
    Resolution(
        "Cage angle source and ratio (C18, C36 vs eq. 3.15)",
        "C18 theta_cage = D_inn/D_c theta_r/2 and C36 from theta_d; eq. 3.15 gives the cage "
        "speed from the inner race, omega_inn r_inn/(2 (r_inn + r_b))",
        "eq. 3.15 as the plant: theta_cage1 = k_cage theta_inn, theta_cage2 = k_cage "
        "theta_inn2. The ratio is numeric; the angle is structural (other incidence, 95,466 "
        "MSO sets instead of 118,996 with theta_r/theta_d; the same isolability)",
    ),
    Resolution(
        "alpha_d vs theta_d''",
        "d10 defines alpha_d = d/dt omega_d, C24 and C30 use theta_d''",
        "one unknown alpha_d in d10, C24, C30",
    ),
    Resolution(
        "m12/m13",
        "m12, m13 measure x_inn1, y_inn1 (bearing 1 again, already m9, m10)",
        "m12: y_x_inn2 = x_inn2, m13: y_y_inn2 = y_inn2 + f13 (eq. 4.1 lists x_inn2, y_inn2)",
    ),
    Resolution(
        "d13..d16",
        "used by the parity relations of r38/r39 and the dependency matrix, never written",
        "d13..d16: the derivatives of x_inn2, dx_inn2, y_inn2, dy_inn2",
    ),
    Resolution(
        "C12 rigid gear vs C29 compliant mesh",
        "C12 omega_d = omega_r/n (rigid, and with the electrical speed) while C29 models "
        "the mesh as a spring-damper with its own deflection",
        "C12 is dropped: the plant's mesh is compliant with the drum angle as its own state; "
        "keeping C12 would claim a redundancy (r12) that the plant does not have",
    ),
    Resolution(
        "C28 vs eq. 3.29",
        "C28 T_Lm = (T_DL + F_SD r_wh)/n, eq. 3.29 T_Lm = J_wh theta_d''/n: two different "
        "load torques, neither the reaction of the compliant mesh",
        "C28: T_Lm = r_p F_SD, the mesh force on the pinion (as the plant)",
    ),
    Resolution(
        "Electrical vs mechanical rotor angle",
        "eq. 3.8/3.9 and d3 call the electrical angle theta_r; C14/C15 use it as the flux "
        "angle; the encoder measures the mechanical angle",
        "theta_r is mechanical (m8), d3: omega_m = d/dt theta_r, C16: omega_e = n_p omega_m, "
        "C14/C15 use n_p theta_r",
    ),
    Resolution(
        "Stator equation sign",
        "eq. 3.10 prints L di/dt = v - R i + omega psi",
        "L di/dt = v - R i - j omega_e psi (the back-EMF), as C8/C9 already have it",
    ),
    Resolution(
        "Complex notation",
        "C3 (v_s), C4 (i_s), C13 (psi_R^s) define complex vectors of the real components",
        "dropped: the declaration is real-valued (alpha/beta components); C14 loses a stray j",
    ),
    Resolution(
        "Ball vectors",
        "C19, C22, C23 (and C37, C40, C41) are n_b-vectors; a scalar C20/C21 cannot "
        "determine the n_b ball forces",
        "C19/C22/C23 are substituted into the two scalar resultant components of the Hertz "
        "force: C22 (x) and C23 (y); C40/C41 for bearing 2; C19/C37 do not appear alone",
    ),
    Resolution(
        "Faults entering several constraints",
        "table 2.4: R_s (C8, C9), Db_out (every ball of C22/C23), F_u (C20, C21), Db_out2, "
        "F_u2 likewise",
        "an unknown signal plus one fault equation each: fe1, fe5, fe6, fe14, fe15",
    ),
    Resolution(
        "Unknown parameters F_ex, F_ey, b, mu",
        "listed as unknown parameters, but its residuals treat them as known",
        "known plant parameters; the faults f2 (b_friction), f9 (mu_wh) enter C11, C30",
    ),
    Resolution(
        "Wire elongation and depth",
        "C26 delta_w = -x_pl - theta_d r_d + delta_0; C34 x_pl - x_pl,init = Z_pl",
        "as the plant: delta_w = x_pl - L_0 - r_d theta_d (wire paid out, depth down), "
        "C34: z_pl = x_pl - x_pl,init with x_pl,init = 0",
    ),
    Resolution(
        "Drum shaft torque",
        "C24 (drum) and C30 (wheel) share T_DL; the plant adds them (one body)",
        "both kept: structurally the same, and a drum-shaft torque sensor (+T_drum) can "
        "measure T_DL",
    ),
)

# The thesis's residuals: constraint sets from its parity relations (section 4.3).
THESIS_RESIDUALS: dict[str, tuple[str, ...]] = {
    "r7": ("C5", "C6", "C7", "m4", "m5", "m6"),
    "r8": ("C1", "C5", "C8", "C15", "d1", "d3", "m1", "m2", "m3", "m4", "m8"),
    "r9": ("C2", "C5", "C6", "C9", "C14", "d2", "d3", "m2", "m3", "m4", "m5", "m8"),
    "r11": (
        "C5",
        "C6",
        "C10",
        "C11",
        "C14",
        "C15",
        "C16",
        "C24",
        "C25",
        "C26",
        "C27",
        "C28",
        "C29",
        "C31",
        "C32",
        "C34",
        "d3",
        "d4",
        "d9",
        "d10",
        "d11",
        "m4",
        "m5",
        "m7",
        "m8",
        "m11",
    ),
    "r12": ("C12", "d3", "d9", "m7", "m8"),
    "r20": ("C17", "C18", "C19", "C20", "C22", "C23", "d5", "d6", "m8", "m9", "m10"),
    "r21": ("C17", "C18", "C19", "C21", "C22", "C23", "d7", "d8", "m8", "m9", "m10"),
    "r30": (
        "C24",
        "C25",
        "C26",
        "C27",
        "C29",
        "C30",
        "C31",
        "C32",
        "C34",
        "d3",
        "d9",
        "d10",
        "d11",
        "m7",
        "m8",
        "m11",
    ),
    "r33": ("C25", "C26", "C27", "C31", "C32", "C33", "C34", "d9", "d11", "d12", "m7", "m11"),
    "r38": ("C35", "C36", "C37", "C38", "C40", "C41", "d13", "d14", "m7", "m12", "m13"),
    "r39": ("C35", "C36", "C37", "C39", "C40", "C41", "d15", "d16", "m7", "m12", "m13"),
}

# Figure 4.8: the faults each residual is claimed to respond to (its columns, in the order
# R_s b lambda_m theta_r Db_out F_u X_inn C_k mu_wh theta_g Db_out2 F_u2 Y_inn2 A_w Z_pl,
# are f1..f10, f14, f15, f13, f11, f12 of table 2.4).
FIGURE_4_8: dict[str, tuple[str, ...]] = {
    "r7": ("f3",),
    "r8": ("f1", "f2", "f3", "f4", "f8", "f9", "f11"),
    "r9": ("f1", "f2", "f3", "f4", "f8", "f9", "f11"),
    "r11": ("f2", "f3", "f4", "f8", "f9", "f10", "f11", "f12"),
    "r12": ("f2", "f4", "f8", "f9", "f10"),
    "r20": ("f4", "f5", "f6", "f7"),
    "r21": ("f4", "f5", "f6", "f7"),
    "r30": ("f2", "f4", "f8", "f9", "f10", "f11", "f12"),
    "r33": ("f2", "f8", "f9", "f10", "f11", "f12"),
    "r38": ("f10", "f13", "f14", "f15"),
    "r39": ("f10", "f13", "f14", "f15"),
}

_DROPPED = frozenset({"C3", "C4", "C12", "C13"})
_FOLDED = {"C19": ("C22", "C23"), "C37": ("C40", "C41")}
_FAULT_EQUATIONS = {
    "fe1": ("C8", "C9"),
    "fe5": ("C22", "C23"),
    "fe6": ("C20", "C21"),
    "fe14": ("C40", "C41"),
    "fe15": ("C38", "C39"),
}


def translate(constraints: tuple[str, ...]) -> tuple[str, ...]:
    """A thesis constraint set in the declaration's terms.

    Constraints the declaration drops (C3, C4, C12, C13) go; folded ones (C19, C37) become
    the resultant-force constraints; the fault equation of a parameter the set uses is added
    (fe1 with C8/C9, fe5 with C22/C23, ...), and C16 (electrical from mechanical speed) with
    the stator equations C8/C9, whose speed the thesis takes from d3 directly.
    """
    out: list[str] = []
    for c in constraints:
        if c in _DROPPED:
            continue
        out.extend(_FOLDED.get(c, (c,)))
    for fe, users in _FAULT_EQUATIONS.items():
        if any(u in out for u in users):
            out.append(fe)
    if ("C8" in out or "C9" in out) and "C16" not in out:
        out.append("C16")
    return tuple(dict.fromkeys(out))
