"""Residual generators the service can realise, and the choice of a small set of them.

A residual generator is an MSO set with one of its constraints as the *residual
constraint*: the others, matched to the unknowns, compute every unknown from the
measurements (a sequential residual generator), and the residual constraint, evaluated,
is the residual. The service can *differentiate* measured signals but not *integrate*
(that needs initial conditions of unmeasured states), so a generator is realisable when
its matching has derivative (or purely algebraic) causality. The matchings come from the
toolbox; the computation sequence, the derivative orders and the selection are our own
(see :mod:`pywinch.structure.analysis` for why the toolbox's own do not serve).

Selection: the target is the model's isolability under derivative causality (toolbox
``IsolabilityAnalysis(causality="der")``); a greedy cover picks from a pool of realisable
residuals the ones that meet the most open requirements (detect f_i; isolate f_i from f_j)
per constraint they use (small, local residuals first); residuals that the others make
redundant are then dropped. Each pick records what it adds. Two pools:

- :func:`select_from_library`: named generators, in practice the diagnosis service's
  library (:mod:`pywinch.structure.service`) — the design's residual set;
- :func:`select_residuals`: the realisable residuals of *all* MSO sets up to a size bound
  — the structural best, what a richer generator library could reach.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, maximum_bipartite_matching

from pywinch.structure.analysis import StructuralAnalysis, isolability_from_fsm
from pywinch.structure.conditions import CONDITIONS, blind_conditions

__all__ = [
    "THESIS_RESIDUAL_CONSTRAINTS",
    "ComputationStep",
    "Residual",
    "Selection",
    "realise",
    "select_from_library",
    "select_residuals",
]

# Preferred residual constraints: the balance equations a residual naturally tests, then
# the thesis's other residual constraints (C7: i_a + i_b + i_c = 0).
_BALANCES = ("C11", "C30", "C33", "C20", "C21", "C38", "C39", "C8", "C9", "C7")

# Constraints the thesis's eleven residuals test (its r-number = the constraint number).
THESIS_RESIDUAL_CONSTRAINTS = (
    "C7",
    "C8",
    "C9",
    "C11",
    "C12",
    "C20",
    "C21",
    "C30",
    "C33",
    "C38",
    "C39",
)


@dataclass(frozen=True)
class ComputationStep:
    """One step of a sequential residual generator: constraints solved for unknowns."""

    constraints: tuple[str, ...]
    solves: tuple[str, ...]
    kind: str  # "algebraic", "derivative" (d/dt of a computed signal), "algebraic loop"


@dataclass(frozen=True)
class Residual:
    """A realisable residual generator."""

    mso: tuple[int, ...]  # constraint indices
    residual_constraint: int
    steps: tuple[ComputationStep, ...]
    derivatives: dict[str, int]  # sensor name -> highest derivative order needed
    signature: int  # fault bitmask
    causality: str  # "algebraic" or "derivative"


@dataclass
class Selection:
    """The chosen residuals, in pick order, with what each one adds."""

    residuals: list[Residual]
    gains: list[dict[str, list[str]]]  # per residual: "detects", "isolates" ("fi|fj")
    target_im: np.ndarray
    achieved_im: np.ndarray
    uncovered: list[str] = field(default_factory=list)  # target requirements not met
    names: list[str] = field(default_factory=list)  # library selections: generator names


class _Realiser:
    """Derivative-causality sequential residual generators of MSO sets (own code, fast:
    one bipartite matching per MSO instead of one toolbox matching per constraint)."""

    def __init__(self, analysis: StructuralAnalysis, max_derivative: int) -> None:
        self.analysis = analysis
        self.max_derivative = max_derivative
        x = np.asarray(analysis.toolbox.X)
        self.cols = [tuple(int(c) for c in np.nonzero(x[r])[0]) for r in range(x.shape[0])]
        # derivative causality: a differential constraint may not compute its state
        self.der_cols = [tuple(c for c in cs if x[r, c] != 2) for r, cs in enumerate(self.cols)]
        self.state = [
            int(np.nonzero(x[r] == 2)[0][0]) if (x[r] == 2).any() else -1 for r in range(x.shape[0])
        ]
        cons = analysis.model.constraints
        kind_rank = {"algebraic": 20, "fault": 21, "differential": 22, "measurement": 23}
        self.rank = [
            _BALANCES.index(c.name) if c.name in _BALANCES else kind_rank[c.kind] for c in cons
        ]
        self.known = [
            tuple(analysis.model.measurement_of(k).name for k in t.known)
            for t in analysis.model.incidence
        ]
        self.cache: dict[tuple[int, ...], Residual | None] = {}

    def _matching(self, rows: list[int], cols: list[int]) -> np.ndarray:
        ci = {c: i for i, c in enumerate(cols)}
        ri: list[int] = []
        cj: list[int] = []
        for i, r in enumerate(rows):
            for c in self.der_cols[r]:
                ri.append(i)
                cj.append(ci[c])
        graph = sp.csr_matrix((np.ones(len(ri)), (ri, cj)), shape=(len(rows), len(cols)))
        matched: np.ndarray = maximum_bipartite_matching(graph, perm_type="row")
        return matched  # matched[col] = row position, -1 if unmatched

    def _candidates(self, mso: tuple[int, ...]) -> list[int]:
        """Constraints that a derivative-causality matching can leave unmatched."""
        rows = list(mso)
        cols = sorted({c for r in rows for c in self.cols[r]})
        owner = self._matching(rows, cols)
        if (owner < 0).any():
            return []
        matched_rows = set(int(i) for i in owner)
        free = [i for i in range(len(rows)) if i not in matched_rows]
        ci = {c: i for i, c in enumerate(cols)}
        reach = set(free)
        todo = list(free)
        while todo:  # alternating paths: free row -> column -> its matched row
            i = todo.pop()
            for c in self.der_cols[rows[i]]:
                j = int(owner[ci[c]])
                if j not in reach:
                    reach.add(j)
                    todo.append(j)
        return sorted((rows[i] for i in reach), key=lambda r: (self.rank[r], r))

    def _generator(self, mso: tuple[int, ...], red: int) -> Residual | None:
        a = self.analysis
        rows = [r for r in mso if r != red]
        cols = sorted({c for r in rows for c in self.cols[r]})
        owner = self._matching(rows, cols)
        if (owner < 0).any():
            return None
        solved_by = {cols[k]: rows[int(owner[k])] for k in range(len(cols))}
        solves: dict[int, int] = {r: c for c, r in solved_by.items()}
        deps = {r: {solved_by[c] for c in self.cols[r] if solved_by[c] != r} for r in rows}
        n, labels = connected_components(
            sp.csr_matrix(
                (
                    np.ones(sum(len(d) for d in deps.values())),
                    (
                        [rows.index(r) for r in rows for _ in deps[r]],
                        [rows.index(d) for r in rows for d in deps[r]],
                    ),
                ),
                shape=(len(rows), len(rows)),
            ),
            directed=True,
            connection="strong",
        )
        block = {r: int(labels[i]) for i, r in enumerate(rows)}
        members: dict[int, list[int]] = {}
        for r in rows:
            members.setdefault(block[r], []).append(r)
        if any(len(members[block[r]]) > 1 and self.state[r] >= 0 for r in rows):
            return None  # a differential loop is an implicit ODE: it needs integration
        orders: dict[int, dict[str, int]] = {}
        steps: list[ComputationStep] = []
        done: set[int] = set()
        names, xnames = a.toolbox.e, a.toolbox.x
        while len(done) < n:
            progressed = False
            for b, rs in members.items():
                if b in done or any(
                    block[d] != b and block[d] not in done for r in rs for d in deps[r]
                ):
                    continue
                out: dict[str, int] = {}
                for r in rs:
                    if self.state[r] >= 0 and self.state[r] != solves[r]:  # d/dt
                        src = orders.get(self.state[r], {})
                        out = {k: v + 1 for k, v in src.items()}
                        continue
                    for c in self.cols[r]:
                        if solved_by[c] in rs:
                            continue
                        for k, v in orders.get(c, {}).items():
                            out[k] = max(out.get(k, 0), v)
                    for k in self.known[r]:
                        out.setdefault(k, 0)
                for r in rs:
                    orders[solves[r]] = out
                kind = (
                    "algebraic loop"
                    if len(rs) > 1
                    else ("derivative" if self.state[rs[0]] >= 0 else "algebraic")
                )
                steps.append(
                    ComputationStep(
                        tuple(names[r] for r in rs), tuple(xnames[solves[r]] for r in rs), kind
                    )
                )
                done.add(b)
                progressed = True
            if not progressed:  # pragma: no cover - SCC condensation is acyclic
                return None
        final: dict[str, int] = {}
        for c in self.cols[red]:
            bump = 1 if c == self.state[red] else 0
            for k, v in orders.get(c, {}).items():
                final[k] = max(final.get(k, 0), v + bump)
        for k in self.known[red]:
            final.setdefault(k, 0)
        if max(final.values(), default=0) > self.max_derivative:
            return None
        derivative = any(st.kind == "derivative" for st in steps) or self.state[red] >= 0
        return Residual(
            mso=mso,
            residual_constraint=red,
            steps=tuple(steps),
            derivatives=dict(sorted(final.items())),
            signature=a.signature(mso),
            causality="derivative" if derivative else "algebraic",
        )

    def realise(self, mso: tuple[int, ...]) -> Residual | None:
        """A realisable generator for ``mso`` (None: needs integration or too many
        derivatives); the preferred residual constraint first."""
        if mso not in self.cache:
            found = None
            for red in self._candidates(mso)[:6]:
                found = self._generator(mso, red)
                if found is not None:
                    break
            self.cache[mso] = found
        return self.cache[mso]


def realise(
    analysis: StructuralAnalysis, mso: tuple[int, ...], max_derivative: int = 2
) -> Residual | None:
    """A derivative-causality residual generator of ``mso`` needing at most
    ``max_derivative`` derivatives of any measurement, or None."""
    return _Realiser(analysis, max_derivative).realise(mso)


def _requirements(
    target_im: np.ndarray, detectable: list[int], conditions: int = 0
) -> set[tuple[int, int]]:
    """(i, -1): detect fault i; (i, j): isolate fault i from fault j; (i, -2 - k): detect
    fault i in operating condition k (:data:`pywinch.structure.conditions.CONDITIONS`)."""
    reqs = {(i, -1) for i in detectable}
    reqs |= {(i, -2 - k) for i in detectable for k in range(conditions)}
    n = target_im.shape[0]
    reqs |= {(i, j) for i in range(n) for j in range(n) if i != j and not target_im[i, j]}
    return reqs


def _covers(mask: int, req: tuple[int, int], blind: tuple[int, ...] = ()) -> bool:
    """Does a residual of fault signature ``mask`` (``blind[k]``: the faults it does not
    see in condition k) meet ``req``?"""
    i, j = req
    if not (mask >> i) & 1:
        return False
    if j <= -2:
        k = -2 - j
        return k >= len(blind) or not (blind[k] >> i) & 1
    return j < 0 or not (mask >> j) & 1


def select_residuals(
    analysis: StructuralAnalysis,
    max_derivative: int = 2,
    max_constraints: int = 26,
) -> Selection:
    """A small set of realisable residuals reaching the best isolability achievable with
    them, measured against the isolability of derivative causality.

    Every MSO set of at most ``max_constraints`` constraints is tried (exhaustively);
    those with a derivative-causality generator needing at most ``max_derivative``
    derivatives of any measurement form the pool (per fault signature, the smallest). A
    greedy cover picks from the pool the residual that meets the most open requirements
    (detect f_i; isolate f_i from f_j) per constraint it uses; residuals the others make
    redundant are then dropped. Requirements of derivative causality that no pool residual
    meets are reported as ``uncovered``.
    """
    realiser = _Realiser(analysis, max_derivative)
    pool: dict[int, Residual] = {}  # smallest realisable residual per signature
    for mso in sorted(
        (m for m in analysis.msos if len(m) <= max_constraints), key=lambda m: (len(m), m)
    ):
        res = realiser.realise(mso)
        if res is not None:
            pool.setdefault(res.signature, res)
    return _cover(analysis, list(pool.values()))


def select_from_library(
    analysis: StructuralAnalysis,
    library: dict[str, Residual],
    blind: dict[str, dict[str, tuple[str, ...]]] | None = None,
) -> Selection:
    """A small subset of the named, realised generators ``library`` reaching the best
    isolability they can, against the isolability of derivative causality (the same
    greedy cover as :func:`select_residuals`), and detecting every fault in every
    operating condition of :data:`~pywinch.structure.conditions.CONDITIONS` in which
    some generator of the library sees it (``blind``: generator → fault → conditions in
    which it does not; default the declared
    :func:`~pywinch.structure.conditions.blind_conditions`). So sensitivity, not only
    structure, decides: a generator structurally redundant with another stays when it sees
    a fault where the other is blind. ``Selection.names`` names the picks; ``uncovered``
    lists the requirements of derivative causality no generator of the library meets."""
    if blind is None:
        blind = {name: blind_conditions(name) for name in library}
    faults = analysis.faults
    masks = {
        name: tuple(
            sum(1 << faults.index(f) for f, cs in blind.get(name, {}).items() if c in cs)
            for c in CONDITIONS
        )
        for name in library
    }
    selection = _cover(
        analysis, list(library.values()), [masks[name] for name in library], len(CONDITIONS)
    )
    selection.names = [
        next(name for name, r in library.items() if r is res) for res in selection.residuals
    ]
    return selection


def _cover(
    analysis: StructuralAnalysis,
    pool: list[Residual],
    blind: list[tuple[int, ...]] | None = None,
    conditions: int = 0,
) -> Selection:
    """Greedy cover of the derivative-causality requirements by ``pool`` (ties: the
    earlier one), then residuals the others make redundant dropped. With ``blind``
    (per pool residual, per condition the fault mask it does not see there) the
    requirements include detecting each fault in each of ``conditions`` conditions, where
    any pool residual can; the ones none can are not requirements (not visible there)."""
    faults = analysis.faults
    target = analysis.isolability("der")
    detectable = [faults.index(f) for f in analysis.detectability("der")[0]]
    blinds = blind if blind is not None else [() for _ in pool]
    where = {id(r): b for r, b in zip(pool, blinds, strict=True)}
    all_reqs = _requirements(target, detectable, conditions if blind is not None else 0)

    def covers(r: Residual, q: tuple[int, int]) -> bool:
        return _covers(r.signature, q, where[id(r)])

    # a condition matters for a fault only where some residual seeing it is blind there
    all_reqs = {
        q
        for q in all_reqs
        if q[1] > -2 or any((r.signature >> q[0]) & 1 and not covers(r, q) for r in pool)
    }
    invisible = {q for q in all_reqs if q[1] <= -2 and not any(covers(r, q) for r in pool)}
    unmet = sorted(q for q in all_reqs - invisible if not any(covers(r, q) for r in pool))
    reachable = all_reqs - set(unmet) - invisible
    chosen: list[Residual] = []
    # structure first, then the conditions: the structural picks keep their order (the
    # alarm bits), the residuals that see where those are blind come after them
    for phase in ({q for q in reachable if q[1] > -2}, {q for q in reachable if q[1] <= -2}):
        open_reqs = {q for q in phase if not any(covers(c, q) for c in chosen)}
        while open_reqs:
            best = max(
                pool,
                key=lambda r: (
                    sum(covers(r, q) for q in open_reqs) / len(r.mso),
                    -max(r.derivatives.values(), default=0),
                    -len(r.mso),
                ),
            )
            chosen.append(best)
            open_reqs = {q for q in open_reqs if not covers(best, q)}
    for res in sorted(chosen, key=lambda r: -len(r.mso)):  # drop redundant ones
        others = [r for r in chosen if r is not res]
        if all(any(covers(o, q) for o in others) for q in reachable):
            chosen = others
    names = list(CONDITIONS)
    gains: list[dict[str, list[str]]] = []
    covered: set[tuple[int, int]] = set()
    for res in chosen:
        new = {q for q in reachable if q not in covered and covers(res, q)}
        covered |= new
        gain = {
            "detects": sorted((faults[i] for i, j in new if j == -1), key=faults.index),
            "isolates": [f"{faults[i]}|{faults[j]}" for i, j in sorted(new) if j >= 0],
        }
        if blind is not None:
            gain["detects_when"] = [
                f"{faults[i]}|{names[-2 - j]}"
                for i, j in sorted(new, key=lambda q: (q[0], -q[1]))
                if j <= -2
            ]
        gains.append(gain)
    fsm = analysis.fsm([r.mso for r in chosen])
    return Selection(
        residuals=chosen,
        gains=gains,
        target_im=target,
        achieved_im=isolability_from_fsm(fsm) if chosen else np.ones_like(target),
        uncovered=[f"{faults[i]}|{'detect' if j < 0 else faults[j]}" for i, j in unmet],
    )
