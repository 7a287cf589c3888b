"""Campaign specs: the TOML schema, its validation and its expansion into cases.

A spec crosses faults × magnitudes (fractions of each fault's full size) × shapes (step,
ramp) × onsets × profiles × payloads × depths × seeds, and adds healthy runs; see
docs/campaign.md for the format. :func:`load_spec` reads and checks a file (a
:class:`SpecError` names the key in one line); :func:`expand` turns a spec into
:class:`Case` s with stable ids and seeds: the same spec gives the same cases in the same
order, and a case's seed depends only on the campaign seed and its id, so adding a profile
or a fraction does not change the other cases.

Scenario values (payload, depth, profile keys, fault values) are checked by the plant core
when a case runs, the one judge of them (the same checks as ``pywinch simulate``): a value
it refuses makes that case fail with the core's message, the others run.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pywinch.errors import Error
from pywinch.plant import FAULT_MODES, FAULTS, PROFILES, FaultEvent, Scenario
from pywinch.textfile import TextFileError, read_text

__all__ = [
    "CampaignSpec",
    "Case",
    "FaultSpec",
    "HealthySpec",
    "MatrixSpec",
    "SpecError",
    "expand",
    "load_spec",
    "parse_spec",
]

SHAPES = ("step", "ramp")
#: The shortest case (the filters' warm-up alone takes a good part of it).
MIN_CASE_S = 1.0
#: The most cases a spec may expand to (a typo such as hours = 2400 is refused, not run).
MAX_CASES = 100_000
#: The keys of ``[targets]`` the report checks (metrics.check_targets).
TARGET_KEYS = {
    "detection",
    "true_in_set",
    "wrong_single",
    "unique_full",
    "median_delay_full_s",
    "false_alarms",
    "size_full",
}
_TOP = {"campaign", "profiles", "conditions", "faults", "matrix", "healthy", "targets"}


class SpecError(Error):
    """A campaign spec that cannot be run; the message names the file and the key."""


@dataclass(frozen=True)
class FaultSpec:
    """One fault of the campaign and its full magnitude.

    ``mode`` is the injection mode (``set``, ``offset``, ``scale``); the value injected at
    fraction a is ``nominal + a·(full − nominal)`` for ``set`` (``nominal``: the healthy
    value, 0 by default), ``a·full`` for ``offset`` and ``1 + a·(full − 1)`` for
    ``scale``. ``unit`` and ``size`` say what the full magnitude is in the fault's own unit
    (for the report); ``size`` defaults to |full − nominal| (set), |full| (offset) or
    |1 − full| (scale)."""

    fault: str
    mode: str
    full: float
    nominal: float = 0.0
    unit: str = ""
    size: float | None = None

    def value(self, fraction: float) -> float:
        """The injected value at ``fraction`` of the full magnitude."""
        if self.mode == "set":
            return self.nominal + fraction * (self.full - self.nominal)
        if self.mode == "scale":
            return 1.0 + fraction * (self.full - 1.0)
        return fraction * self.full

    def magnitude(self, fraction: float) -> float:
        """The fault's size at ``fraction``, in its own unit."""
        if self.size is not None:
            return fraction * self.size
        if self.mode == "set":
            return fraction * abs(self.full - self.nominal)
        if self.mode == "scale":
            return fraction * abs(1.0 - self.full)
        return fraction * abs(self.full)


@dataclass(frozen=True)
class MatrixSpec:
    """One grid of fault cases (a spec may give several ``[[matrix]]`` blocks, e.g. steps
    at every fraction and ramps at full magnitude only)."""

    fractions: tuple[float, ...]
    shapes: tuple[str, ...]
    ramp_time: float
    onsets: tuple[float, ...]
    seeds: int
    profiles: tuple[str, ...]
    faults: tuple[str, ...]


@dataclass(frozen=True)
class HealthySpec:
    """Healthy runs: ``hours`` of operation in cases of ``case_length`` seconds, cycling
    through the profiles × payloads × depths given (default: the campaign's)."""

    hours: float
    case_length: float
    profiles: tuple[str, ...]
    payload_kg: tuple[float, ...]
    depth_m: tuple[float, ...]


@dataclass(frozen=True)
class CampaignSpec:
    """A checked campaign spec (what :func:`load_spec` returns)."""

    name: str
    seed: int
    duration: float
    settle: float
    profiles: Mapping[str, Mapping[str, float | str]]
    payload_kg: tuple[float, ...]
    depth_m: tuple[float, ...]
    faults: tuple[FaultSpec, ...]
    matrices: tuple[MatrixSpec, ...]
    healthy: HealthySpec | None
    targets: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""


@dataclass(frozen=True)
class Case:
    """One run of a campaign: the scenario and the truth to score it against.

    ``fault`` is None for a healthy case; ``fraction``, ``shape``, ``onset`` and
    ``magnitude`` (in the fault's own unit) describe the injected fault."""

    id: str
    seed: int
    duration: float
    profile_name: str
    profile: Mapping[str, float | str]
    payload_kg: float
    depth_m: float
    fault: str | None = None
    mode: str = ""
    value: float = 0.0
    fraction: float = 0.0
    shape: str = ""
    onset: float = 0.0
    ramp_time: float = 0.0
    magnitude: float = 0.0
    unit: str = ""

    @property
    def healthy(self) -> bool:
        """No fault injected."""
        return self.fault is None

    def scenario(self) -> Scenario:
        """The plant scenario of this case."""
        faults = []
        if self.fault is not None:
            faults.append(
                FaultEvent(
                    self.fault,
                    self.mode,
                    self.value,
                    self.onset,
                    self.shape,
                    self.ramp_time if self.shape == "ramp" else 0.0,
                )
            )
        return Scenario(
            name=self.id,
            duration=self.duration,
            seed=self.seed,
            noise=True,
            profile=dict(self.profile),
            params={"m_pl": self.payload_kg, "z_init": self.depth_m},
            faults=faults,
        )


# ---- validation ------------------------------------------------------------------------
class _Reader:
    """Typed access to a TOML table with errors that name the key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, what: str) -> SpecError:
        return SpecError(f"{self.source}: {key}: {what}")

    def table(self, data: Mapping[str, Any], key: str, *, required: bool = True) -> dict[str, Any]:
        name = key.rsplit(".", 1)[-1]
        if name not in data:
            if required:
                raise self.fail(key, "missing table")
            return {}
        value = data[name]
        if not isinstance(value, dict):
            raise self.fail(key, f"must be a table, not {_kind(value)}")
        return value

    def number(
        self,
        data: Mapping[str, Any],
        key: str,
        default: float | None = None,
        *,
        positive: bool = False,
        nonnegative: bool = False,
    ) -> float:
        name = key.rsplit(".", 1)[-1]
        if name not in data:
            if default is None:
                raise self.fail(key, "missing")
            return default
        return self.check_number(data[name], key, positive=positive, nonnegative=nonnegative)

    def check_number(
        self, value: Any, key: str, *, positive: bool = False, nonnegative: bool = False
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"must be a number, not {_kind(value)}")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(key, "must be finite")
        if positive and v <= 0:
            raise self.fail(key, f"must be > 0, not {value}")
        if nonnegative and v < 0:
            raise self.fail(key, f"must be >= 0, not {value}")
        return v

    def numbers(
        self,
        data: Mapping[str, Any],
        key: str,
        default: Sequence[float] | None = None,
        *,
        positive: bool = False,
        nonnegative: bool = False,
    ) -> tuple[float, ...]:
        name = key.rsplit(".", 1)[-1]
        if name not in data:
            if default is None:
                raise self.fail(key, "missing")
            return tuple(default)
        value = data[name]
        if isinstance(value, int | float) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, list) or not value:
            raise self.fail(key, f"must be a non-empty list of numbers, not {_kind(value)}")
        out = tuple(
            self.check_number(v, f"{key}[{k}]", positive=positive, nonnegative=nonnegative)
            for k, v in enumerate(value)
        )
        if len(set(out)) != len(out):
            raise self.fail(key, "has a value twice")
        return out

    def string(self, data: Mapping[str, Any], key: str, default: str | None = None) -> str:
        name = key.rsplit(".", 1)[-1]
        if name not in data:
            if default is None:
                raise self.fail(key, "missing")
            return default
        value = data[name]
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"must be a non-empty string, not {_kind(value)}")
        return value

    def strings(
        self, data: Mapping[str, Any], key: str, allowed: Sequence[str], default: Sequence[str]
    ) -> tuple[str, ...]:
        name = key.rsplit(".", 1)[-1]
        if name not in data:
            return tuple(default)
        value = data[name]
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value:
            raise self.fail(key, f"must be a non-empty list of strings, not {_kind(value)}")
        for k, v in enumerate(value):
            if v not in allowed:
                raise self.fail(f"{key}[{k}]", f"unknown {v!r} (one of {', '.join(allowed)})")
        if len(set(value)) != len(value):
            raise self.fail(key, "has a value twice")
        return tuple(value)

    def integer(self, data: Mapping[str, Any], key: str, default: int, *, minimum: int) -> int:
        name = key.rsplit(".", 1)[-1]
        value = data.get(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, not {_kind(value)}")
        if value < minimum:
            raise self.fail(key, f"must be >= {minimum}, not {value}")
        return value

    def known(self, data: Mapping[str, Any], key: str, allowed: set[str]) -> None:
        for name in data:
            if name not in allowed:
                where = f"{key}.{name}" if key else name
                raise self.fail(where, f"unknown key (known: {', '.join(sorted(allowed))})")


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return "a list" if value else "an empty list"
    if isinstance(value, dict):
        return "a table"
    return f"{type(value).__name__} {value!r}"


def _profiles(rd: _Reader, data: Mapping[str, Any]) -> dict[str, dict[str, float | str]]:
    raw = data.get("profiles")
    if raw is None:
        raise rd.fail("profiles", "missing: at least one [[profiles]] table")
    if not isinstance(raw, list) or not raw or not all(isinstance(p, dict) for p in raw):
        raise rd.fail("profiles", "must be an array of tables ([[profiles]])")
    out: dict[str, dict[str, float | str]] = {}
    for k, p in enumerate(raw):
        key = f"profiles[{k}]"
        name = rd.string(p, f"{key}.name")
        if name in out:
            raise rd.fail(f"{key}.name", f"profile {name!r} given twice")
        kind = rd.string(p, f"{key}.kind")
        if kind not in PROFILES:
            raise rd.fail(f"{key}.kind", f"unknown profile {kind!r} (one of {', '.join(PROFILES)})")
        profile: dict[str, float | str] = {"kind": kind}
        for item, value in p.items():
            if item not in ("name", "kind"):
                profile[item] = rd.check_number(value, f"{key}.{item}")
        out[name] = profile
    return out


def _faults(rd: _Reader, data: Mapping[str, Any]) -> tuple[FaultSpec, ...]:
    raw = data.get("faults", [])
    if not isinstance(raw, list) or not all(isinstance(f, dict) for f in raw):
        raise rd.fail("faults", "must be an array of tables ([[faults]])")
    out: list[FaultSpec] = []
    seen: set[str] = set()
    for k, f in enumerate(raw):
        key = f"faults[{k}]"
        rd.known(f, key, {"fault", "mode", "full", "nominal", "unit", "size"})
        fault = rd.string(f, f"{key}.fault")
        if fault not in FAULTS:
            raise rd.fail(f"{key}.fault", f"unknown fault {fault!r} (f1..f{len(FAULTS)})")
        if fault in seen:
            raise rd.fail(f"{key}.fault", f"{fault} given twice")
        seen.add(fault)
        mode = rd.string(f, f"{key}.mode")
        if mode not in ("set", "offset", "scale") or mode not in FAULT_MODES:
            raise rd.fail(f"{key}.mode", f"must be set, offset or scale, not {mode!r}")
        size = rd.number(f, f"{key}.size", -1.0)
        out.append(
            FaultSpec(
                fault,
                mode,
                rd.number(f, f"{key}.full"),
                rd.number(f, f"{key}.nominal", 0.0),
                rd.string(f, f"{key}.unit", "-"),
                None if size < 0 else size,
            )
        )
    return tuple(out)


def _case_length(rd: _Reader, h: Mapping[str, Any]) -> float:
    length = rd.number(h, "healthy.case_length", positive=True)
    if length < MIN_CASE_S:
        raise rd.fail("healthy.case_length", f"must be >= {MIN_CASE_S:g} s, not {length:g}")
    return length


def _matrix(
    rd: _Reader,
    m: Mapping[str, Any],
    key: str,
    profiles: Mapping[str, Any],
    faults: Sequence[str],
    duration: float,
    settle: float,
) -> MatrixSpec:
    rd.known(m, key, {"fractions", "shapes", "ramp_time", "onsets", "seeds", "profiles", "faults"})
    onsets = rd.numbers(m, f"{key}.onsets", [max(10.0, settle)], nonnegative=True)
    for k, onset in enumerate(onsets):
        if onset < settle:
            raise rd.fail(f"{key}.onsets[{k}]", f"{onset} is before campaign.settle ({settle} s)")
        if onset >= duration:
            raise rd.fail(
                f"{key}.onsets[{k}]", f"{onset} is not before the end of a case ({duration} s)"
            )
    return MatrixSpec(
        fractions=rd.numbers(m, f"{key}.fractions", [1.0], positive=True),
        shapes=rd.strings(m, f"{key}.shapes", SHAPES, ["step"]),
        ramp_time=rd.number(m, f"{key}.ramp_time", 10.0, positive=True),
        onsets=onsets,
        seeds=rd.integer(m, f"{key}.seeds", 1, minimum=1),
        profiles=rd.strings(m, f"{key}.profiles", list(profiles), list(profiles)),
        faults=rd.strings(m, f"{key}.faults", list(faults), list(faults)),
    )


def parse_spec(data: Mapping[str, Any], source: str = "spec") -> CampaignSpec:
    """A checked :class:`CampaignSpec` from parsed TOML (a :class:`SpecError` names the
    first wrong key)."""
    rd = _Reader(source)
    rd.known(data, "", _TOP)
    camp = rd.table(data, "campaign")
    rd.known(camp, "campaign", {"name", "seed", "duration", "settle", "description"})
    profiles = _profiles(rd, data)
    cond = rd.table(data, "conditions", required=False)
    rd.known(cond, "conditions", {"payload_kg", "depth_m"})
    payloads = rd.numbers(cond, "conditions.payload_kg", [20.0])
    depths = rd.numbers(cond, "conditions.depth_m", [10.0])
    faults = _faults(rd, data)
    duration = rd.number(camp, "campaign.duration", 30.0, positive=True)
    if duration < MIN_CASE_S:
        raise rd.fail("campaign.duration", f"must be >= {MIN_CASE_S:g} s, not {duration:g}")
    settle = rd.number(camp, "campaign.settle", 0.0, nonnegative=True)
    raw = data.get("matrix", [])
    blocks = [raw] if isinstance(raw, dict) else raw
    if not isinstance(blocks, list) or not all(isinstance(b, dict) for b in blocks):
        raise rd.fail("matrix", "must be a table or an array of tables ([[matrix]])")
    if faults and not blocks:
        raise rd.fail("matrix", "missing: the [[faults]] need a [matrix] to cross them with")
    names = [f.fault for f in faults]
    matrices = tuple(
        _matrix(
            rd,
            b,
            "matrix" if isinstance(raw, dict) else f"matrix[{k}]",
            profiles,
            names,
            duration,
            settle,
        )
        for k, b in enumerate(blocks)
    )
    n_fault_cases = sum(
        len(mx.faults) * len(mx.fractions) * len(mx.shapes) * len(mx.profiles) * len(mx.onsets)
        * mx.seeds * len(payloads) * len(depths)
        for mx in matrices
    )  # fmt: skip
    if n_fault_cases > MAX_CASES:
        raise rd.fail("matrix", f"makes {n_fault_cases} cases (at most {MAX_CASES})")
    healthy = None
    if "healthy" in data:
        h = rd.table(data, "healthy")
        rd.known(h, "healthy", {"hours", "case_length", "profiles", "payload_kg", "depth_m"})
        healthy = HealthySpec(
            rd.number(h, "healthy.hours", positive=True),
            _case_length(rd, h),
            rd.strings(h, "healthy.profiles", list(profiles), list(profiles)),
            rd.numbers(h, "healthy.payload_kg", payloads),
            rd.numbers(h, "healthy.depth_m", depths),
        )
    if healthy is not None and healthy.hours * 3600.0 / healthy.case_length > MAX_CASES:
        raise rd.fail("healthy.hours", f"makes more than {MAX_CASES} cases of case_length")
    if not faults and healthy is None:
        raise rd.fail("faults", "the spec has neither [[faults]] nor [healthy]: nothing to run")
    targets = rd.table(data, "targets", required=False)
    rd.known(targets, "targets", TARGET_KEYS)
    size_full = rd.table(targets, "targets.size_full", required=False)
    rd.known(size_full, "targets.size_full", {"tolerance", "faults"})
    if size_full:
        rd.number(size_full, "targets.size_full.tolerance", 0.2, positive=True)
        names = size_full.get("faults", [])
        bad = [f for f in names if f not in FAULTS] if isinstance(names, list) else [names]
        if bad:
            raise rd.fail(
                "targets.size_full.faults", f"unknown faults {bad!r} (f1..f{len(FAULTS)})"
            )
    seed = camp.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise rd.fail("campaign.seed", f"must be an integer, not {_kind(seed)}")
    return CampaignSpec(
        name=rd.string(camp, "campaign.name"),
        seed=seed,
        duration=duration,
        settle=settle,
        profiles=profiles,
        payload_kg=payloads,
        depth_m=depths,
        faults=faults,
        matrices=matrices,
        healthy=healthy,
        targets=dict(targets),
        source=source,
    )


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and check a campaign spec file."""
    p = Path(path)
    try:
        text = read_text(p, "campaign spec")
    except TextFileError as exc:
        raise SpecError(str(exc)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{p}: not valid TOML: {exc}") from None
    return parse_spec(data, str(p))


# ---- expansion ---------------------------------------------------------------------------
def case_seed(campaign_seed: int, case_id: str) -> int:
    """The plant seed of a case: from the campaign seed and the case id only."""
    digest = hashlib.sha256(f"{campaign_seed}:{case_id}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def _num(x: float) -> str:
    return f"{x:g}"


def expand(spec: CampaignSpec) -> list[Case]:
    """Every case of the spec, fault cases first (matrix by matrix), in a stable order with
    stable ids; a :class:`SpecError` if two matrices give the same case."""
    cases: list[Case] = []
    seen: dict[str, str] = {}
    by_name = {f.fault: f for f in spec.faults}
    for k, mx in enumerate(spec.matrices):
        where = f"matrix[{k}]" if len(spec.matrices) > 1 else "matrix"
        grid = itertools.product(
            mx.faults,
            mx.fractions,
            mx.shapes,
            mx.profiles,
            spec.payload_kg,
            spec.depth_m,
            mx.onsets,
            range(mx.seeds),
        )
        for name, a, shape, prof, m, z, onset, s in grid:
            f = by_name[name]
            cid = f"{name}-a{_num(a)}-{shape}-{prof}-m{_num(m)}-z{_num(z)}-t{_num(onset)}-s{s}"
            if cid in seen:
                raise SpecError(f"{spec.source}: {where}: case {cid} is also in {seen[cid]}")
            seen[cid] = where
            cases.append(
                Case(
                    id=cid,
                    seed=case_seed(spec.seed, cid),
                    duration=spec.duration,
                    profile_name=prof,
                    profile=spec.profiles[prof],
                    payload_kg=m,
                    depth_m=z,
                    fault=name,
                    mode=f.mode,
                    value=f.value(a),
                    fraction=a,
                    shape=shape,
                    onset=onset,
                    ramp_time=mx.ramp_time if shape == "ramp" else 0.0,
                    magnitude=f.magnitude(a),
                    unit=f.unit,
                )
            )
    h = spec.healthy
    if h is not None:
        combos = list(itertools.product(h.profiles, h.payload_kg, h.depth_m))
        n = math.ceil(h.hours * 3600.0 / h.case_length - 1e-9)
        for k in range(n):
            prof, m, z = combos[k % len(combos)]
            cid = f"healthy-{k:04d}-{prof}-m{_num(m)}-z{_num(z)}"
            cases.append(
                Case(
                    id=cid,
                    seed=case_seed(spec.seed, cid),
                    duration=h.case_length,
                    profile_name=prof,
                    profile=spec.profiles[prof],
                    payload_kg=m,
                    depth_m=z,
                )
            )
    return cases
