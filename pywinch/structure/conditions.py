"""Operating conditions in which a residual is blind to a fault it structurally sees.

Structure says which residual *can* respond to which fault; it does not say that the
response is there at every operating point. For some pairs the partial derivative of the
residual with respect to the fault vanishes identically in a named condition:

- viscous faults (f2 Δb, f9 Δμ_wh) produce a torque ∝ speed: zero at **standstill**;
- an outer-race defect (f5, f14) relieves a ball only while one rolls over the dent:
  nothing at **standstill**; and the relieved contact force points along the ball's
  direction, which inside the load zone is the load line (y): the x equations (r20, r38)
  see only its small x component, zero for a dent **on the load line**;
- a probe bias enters the *other* axis's equation through the cross stiffness
  ∂F_x/∂y = ∂F_y/∂x = Σ 1.5 C_eq δ_j^½ cos θ_j sin θ_j, which vanishes when the loaded
  balls sit **symmetric about the load line** (e.g. one at the bottom: the winch holding);
- an unbalance F_u at shaft angle θ enters the x equation as F_u cos θ and the y equation
  as F_u sin θ: one of them vanishes when the unbalance points **along the other axis**
  (at standstill the angle stays there).

These are declared here per service generator (the names of
:data:`pywinch.diagnosis.residuals.GENERATORS`), with the physical reason; the plant's
measured sensitivities (docs/design/issue12-plan.md §1.2-1.3; the fault sensitivity table)
are the evidence. The design's selection (:mod:`pywinch.structure.selection`) uses them:
a fault counts as detected in a condition only by a residual not blind to it there, so a
residual that is structurally redundant but sees a fault where the others are blind
(r39 for f13 at hold, r21 for the bearing-1 defect) stays in the design, and what no
residual can see (f2, f9, f5, f14 at standstill) is reported as not visible.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

__all__ = [
    "BLIND",
    "CONDITIONS",
    "Blindness",
    "blind_conditions",
    "not_visible",
]

# Every condition a residual can be blind in; "operating" is no condition at all (the
# generic operating point): every structural entry is seen there.
CONDITIONS: dict[str, str] = {
    "standstill": "the shaft does not turn (the winch holds a load)",
    "balls_symmetric_about_load": (
        "the loaded balls sit symmetric about the load line (e.g. one at the bottom): "
        "the bearing's cross stiffness dF_x/dy vanishes"
    ),
    "defect_on_load_line": (
        "the race defect lies on the load line: the relieved contact force has no x component"
    ),
    "unbalance_along_x": "the unbalance force points along x (no y component)",
    "unbalance_along_y": "the unbalance force points along y (no x component)",
}


@dataclass(frozen=True)
class Blindness:
    """A residual's response to a fault vanishes in these conditions, for this reason."""

    residual: str
    fault: str
    conditions: tuple[str, ...]
    reason: str


_VISCOUS = "viscous friction torque is proportional to speed"
_DEFECT_STILL = "no ball rolls over the dent"
_DEFECT_X = "the relieved ball force points along the load line (y), not along x"
_CROSS = "a y (x) probe bias enters the x (y) equation only through dF_x/dy"

BLIND: tuple[Blindness, ...] = (
    Blindness("r11", "f2", ("standstill",), _VISCOUS),
    Blindness("r12", "f2", ("standstill",), _VISCOUS),
    Blindness("r11", "f9", ("standstill",), _VISCOUS),
    Blindness("r30", "f9", ("standstill",), _VISCOUS),
    Blindness("r20", "f5", ("standstill", "defect_on_load_line"), f"{_DEFECT_STILL}; {_DEFECT_X}"),
    Blindness("r21", "f5", ("standstill",), _DEFECT_STILL),
    Blindness("r38", "f14", ("standstill", "defect_on_load_line"), f"{_DEFECT_STILL}; {_DEFECT_X}"),
    Blindness("r39", "f14", ("standstill",), _DEFECT_STILL),
    Blindness("r21", "f7", ("balls_symmetric_about_load",), _CROSS),
    Blindness("r38", "f13", ("balls_symmetric_about_load",), _CROSS),
    Blindness("r20", "f6", ("unbalance_along_y",), "F_u enters the x equation as F_u cos θ_r"),
    Blindness("r21", "f6", ("unbalance_along_x",), "F_u enters the y equation as F_u sin θ_r"),
    Blindness("r38", "f15", ("unbalance_along_y",), "F_u2 enters the x equation as F_u2 cos θ_d"),
    Blindness("r39", "f15", ("unbalance_along_x",), "F_u2 enters the y equation as F_u2 sin θ_d"),
)


def blind_conditions(residual: str | None) -> dict[str, tuple[str, ...]]:
    """fault → conditions in which ``residual`` (a service generator name; None: a
    residual outside the library, of which nothing is declared) does not see it."""
    if residual is None:
        return {}
    return {b.fault: b.conditions for b in BLIND if b.residual == residual}


def not_visible(
    faults: Iterable[str],
    signatures: Mapping[str, Iterable[str]],
    blind: Mapping[str, Mapping[str, Iterable[str]]],
) -> dict[str, list[str]]:
    """fault → the conditions in which no residual of ``signatures`` (name → faults it
    structurally sees; ``blind``: name → fault → conditions) sees it. A fault no residual
    sees at all is not listed (it is not detectable, which is said elsewhere)."""
    out: dict[str, list[str]] = {}
    for f in faults:
        seeing = [r for r, sig in signatures.items() if f in set(sig)]
        if not seeing:
            continue
        dark = [c for c in CONDITIONS if all(c in set(blind.get(r, {}).get(f, ())) for r in seeing)]
        if dark:
            out[f] = dark
    return out
