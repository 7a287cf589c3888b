"""A diagnosis session from its files: DBC, design, calibration and diagnosis config.

What ``pywinch diagnose``, ``replay``, ``plot``, ``monitor`` and ``calibrate`` build their
session from, with a one-line :class:`~pywinch.errors.UsageError` for every file or entry
that is not acceptable.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from cantools.database.can import Database

from pywinch.dbc import DbcError, default_dbc, load_dbc
from pywinch.diagnosis.assembly import measurement_streams
from pywinch.diagnosis.design import (
    Calibration,
    DesignError,
    DiagnosisDesign,
    load_calibration,
    load_design,
)
from pywinch.diagnosis.mapping import BusAdapter, MappingError, SignalMap, parse_mapping
from pywinch.diagnosis.model import WinchModel, nominal_model
from pywinch.diagnosis.residuals import GENERATORS
from pywinch.diagnosis.session import DiagnosisSession
from pywinch.errors import UsageError
from pywinch.structure.conditions import not_visible  # pure Python, no toolbox
from pywinch.textfile import TextFileError, load_toml

__all__ = ["DiagnosisConfig", "SessionFiles", "build_session", "coverage", "load_config"]

_CONFIG_KEYS = {"model", "measurements", "signals", "counters"}


@dataclass
class DiagnosisConfig:
    """What a diagnosis config file says."""

    model: WinchModel
    available: set[str] | None = None
    signals: list[SignalMap] = field(default_factory=list)
    counters: dict[str, str] = field(default_factory=dict)
    source: str = ""


def load_config(path: str | None) -> DiagnosisConfig:
    """The model (with [model] overrides), available measurements and signal mapping."""
    if path is None:
        return DiagnosisConfig(nominal_model())
    p = Path(path)
    try:
        data: dict[str, Any] = load_toml(p, "config file")
    except TextFileError as exc:
        raise UsageError(str(exc)) from None
    unknown = set(data) - _CONFIG_KEYS
    if unknown:
        raise UsageError(
            f"{p}: unknown key(s) {', '.join(sorted(unknown))} "
            f"(known: {', '.join(sorted(_CONFIG_KEYS))})"
        )
    overrides = data.get("model", {})
    if not isinstance(overrides, dict) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in overrides.values()
    ):
        raise UsageError(f"{p}: [model] must be a table of parameter = number")
    try:
        model = nominal_model({k: float(v) for k, v in overrides.items()})
    except ValueError as exc:
        raise UsageError(f"{p}: [model]: {exc}") from None
    known = {m for g in GENERATORS.values() for m in g.measurements}
    measurements = data.get("measurements")
    available: set[str] | None = None
    if measurements is not None:
        if not isinstance(measurements, list) or not all(isinstance(m, str) for m in measurements):
            raise UsageError(f"{p}: measurements must be a list of names")
        bad = sorted(set(measurements) - known)
        if bad:
            raise UsageError(
                f"{p}: unknown measurement(s) {', '.join(bad)} (known: {', '.join(sorted(known))})"
            )
        if not measurements:
            raise UsageError(
                f"{p}: measurements = [] leaves no residual to compute: the service would "
                "never decide (list the measurements you have, or leave the key out for all)"
            )
        available = set(measurements)
    signals = data.get("signals", {})
    counters = data.get("counters", {})
    if not isinstance(signals, dict) or not isinstance(counters, dict):
        raise UsageError(f"{p}: [signals] and [counters] must be tables")
    if not all(isinstance(v, str) for v in counters.values()):
        raise UsageError(f'{p}: [counters]: Message = "counter signal"')
    try:
        maps = parse_mapping(signals, str(p))
    except MappingError as exc:
        raise UsageError(str(exc)) from None
    bad = sorted({m.measurement for m in maps} - known)
    if bad:
        raise UsageError(f"{p}: [signals]: unknown measurement(s) {', '.join(bad)}")
    return DiagnosisConfig(model, available, maps, dict(counters), str(p))


class SessionFiles(Protocol):
    """What a session is built from: file paths (None: the shipped default) and the time
    scale of a time-scaled virtual winch. The command line's parsed arguments are one."""

    dbc: str | None
    design: str | None


def build_session(
    files: SessionFiles, *, record: bool = False, calibration: Calibration | None = None
) -> tuple[DiagnosisSession, DiagnosisDesign]:
    """A diagnosis session from ``files`` (``dbc``, ``design`` and, when present,
    ``calibration``, ``config``, ``time_scale``), with clear errors."""
    try:
        db = load_dbc(files.dbc)
        design = load_design(files.design)
        cal = (
            calibration
            if calibration is not None
            else load_calibration(getattr(files, "calibration", None))
        )
    except (DbcError, DesignError) as exc:
        raise UsageError(str(exc)) from None
    uncalibrated = [r for r in design.residuals if r not in cal.residuals]
    if uncalibrated:
        raise UsageError(
            f"{cal.source or 'the calibration'}: no entry for residual(s) "
            f"{', '.join(uncalibrated)} of the design {design.source} (calibrate for this design)"
        )
    config = load_config(getattr(files, "config", None))
    model, available = config.model, config.available
    adapter = None
    if config.signals:
        # A vendor's DBC (--dbc) mapped onto the canonical contract, which the pipeline uses.
        canonical = default_dbc()
        try:
            adapter = BusAdapter(db, canonical, config.signals, config.counters, config.source)
        except MappingError as exc:
            raise UsageError(str(exc)) from None
        db = canonical
        mapped = adapter.measurements
        available = mapped if available is None else available & mapped
    not_computed = _check_measurements(files, design, db, available, adapter is not None)
    try:
        session = DiagnosisSession(
            db,
            design,
            cal,
            model,
            available=available,
            record=record,
            time_scale=getattr(files, "time_scale", 1.0),
        )
    except (KeyError, ValueError) as exc:
        raise UsageError(f"the DBC does not carry what the diagnosis needs: {exc}") from None
    session.adapter = adapter
    session.not_computed = not_computed
    return session, design


def _check_measurements(
    files: SessionFiles,
    design: DiagnosisDesign,
    db: Database,
    available: set[str] | None,
    mapped: bool,
) -> dict[str, tuple[str, ...]]:
    """The design's residuals that cannot be computed, each with the measurements it lacks.

    A residual loses its signals silently never: when the DBC lacks a measurement the
    design needs and the user did not ask for a reduced sensor set (``measurements = [...]``
    in the config, or a vendor mapping that maps only some), it is an error; a reduced set
    that was asked for is returned, for the command to print. A set that leaves no residual
    is an error either way (the service would never decide)."""
    dbc = files.dbc or "the shipped DBC"
    try:
        carried = set(measurement_streams(db))
    except KeyError as exc:
        raise UsageError(f"{dbc}: the DBC does not carry what the diagnosis needs: {exc}") from None
    has = carried if available is None else available & carried
    lacking = {
        r: tuple(sorted(set(GENERATORS[r].measurements) - has))
        for r in design.residuals
        if not set(GENERATORS[r].measurements) <= has
    }
    if available is not None and available - carried:
        raise UsageError(
            f"{dbc}: the config lists measurement(s) {', '.join(sorted(available - carried))} "
            "that the DBC carries in no sensor message"
        )
    if lacking and available is None and not mapped:
        missing = sorted({m for ms in lacking.values() for m in ms})
        raise UsageError(
            f"{dbc}: the DBC carries no signal {', '.join(missing)}, which residual(s) "
            f"{', '.join(lacking)} need; map it in a --config ([signals]) or list the "
            "measurements you have (measurements = [...]) to run without those residuals"
        )
    if len(lacking) == len(design.residuals):
        raise UsageError(
            f"none of the design's residuals ({', '.join(design.residuals)}) can be computed "
            f"from the measurements {', '.join(sorted(has)) or '(none)'}: the service would "
            "never decide"
        )
    return lacking


def coverage(files: SessionFiles) -> dict[str, Any]:
    """What the configured measurements allow: the residuals that can be computed and those
    that cannot, the faults then detectable and isolable, the groups of detectable faults
    that cannot be told apart, and per fault the operating conditions in which none of the
    computed residuals sees it (``not_visible``: e.g. viscous friction at standstill; it is
    detected when the condition changes) (``pywinch diagnose --coverage``)."""
    session, design = build_session(files)
    diag = session.diag
    active = diag.residuals
    suspended = [r for r in design.residuals if r not in active]
    sig = {f: frozenset(r for r in active if f in design.signatures[r]) for f in design.faults}
    detectable = [f for f in design.faults if sig[f]]
    isolable = [f for f in detectable if sum(1 for g in detectable if sig[g] == sig[f]) == 1]
    groups: dict[frozenset[str], list[str]] = {}
    for f in detectable:
        groups.setdefault(sig[f], []).append(f)
    # groups the bearing features split (features.py), and the condition for it
    feature_split = [
        {
            "bearing": b.name,
            "faults": sorted(b.faults.values(), key=lambda f: int(f[1:])),
            "when": "the shaft turns steadily one way for at least 4 ball passes and 1 revolution",
        }
        for b in diag.features.bearings
    ]
    return {
        "measurements": sorted(diag.available),
        "residuals": active,
        "not_computable": suspended,
        "detectable": detectable,
        "not_detectable": [f for f in design.faults if f not in detectable],
        "isolable": isolable,
        "groups": [g for g in groups.values() if len(g) > 1],
        "not_visible": not_visible(
            detectable, {r: design.signatures[r] for r in active}, design.blind
        ),
        "feature_split": feature_split,
    }
