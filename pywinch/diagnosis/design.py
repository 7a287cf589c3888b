"""The diagnosis design and its calibration, as files.

The design (residual set and fault signature matrix) is produced by ``pywinch structure``
and shipped as ``pywinch/data/structure_design.json``; the service loads it, through the
one reader of the file (:func:`pywinch.structure.design.load_design`, which checks its
schema), and never hand-types a signature. The calibration (per-residual healthy mean,
spread, CUSUM drift and threshold) is produced by ``pywinch calibrate`` and shipped as
``pywinch/data/calibration.toml`` for the default plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from pywinch.contract import Message
from pywinch.diagnosis.residuals import GENERATORS
from pywinch.structure.design import DesignError, default_design_path
from pywinch.structure.design import load_design as read_design_file
from pywinch.textfile import TextFileError, load_toml

__all__ = [
    "Calibration",
    "DesignError",
    "DiagnosisDesign",
    "ResidualCalibration",
    "default_calibration_path",
    "default_design_path",
    "load_calibration",
    "load_design",
]


def default_calibration_path() -> Path:
    """The shipped calibration for the default plant."""
    return Path(str(resources.files("pywinch") / "data" / "calibration.toml"))


@dataclass(frozen=True)
class DiagnosisDesign:
    """Residual set (in alarm-bit order) and each residual's fault signature."""

    residuals: tuple[str, ...]
    faults: tuple[str, ...]
    signatures: dict[str, frozenset[str]]
    constraints: dict[str, frozenset[str]]
    source: str = ""
    # residual → fault → operating conditions in which it does not see the fault
    # (the design file's "blind", pywinch/structure/conditions.py); empty: none declared
    blind: dict[str, dict[str, tuple[str, ...]]] = field(default_factory=dict)

    def fsm_rows(self) -> list[list[int]]:
        """The fault signature matrix as 0/1 rows (residuals × faults)."""
        return [[int(f in self.signatures[r]) for f in self.faults] for r in self.residuals]


def load_design(path: str | Path | None = None) -> DiagnosisDesign:
    """Load a design file (default: the shipped one): the schema is checked, and every
    residual must have a runtime generator."""
    p = Path(path) if path is not None else default_design_path()
    data = read_design_file(p)
    faults = tuple(str(f["name"]) for f in data["faults"])
    names: list[str] = []
    signatures: dict[str, frozenset[str]] = {}
    constraints: dict[str, frozenset[str]] = {}
    blind: dict[str, dict[str, tuple[str, ...]]] = {}
    for entry in data["residuals"]:
        name = str(entry["generator"])
        if name not in GENERATORS:
            raise DesignError(
                f"{p}: residual {name} has no runtime generator "
                f"(available: {', '.join(GENERATORS)})"
            )
        if name in signatures:
            raise DesignError(f"{p}: residual {name} is listed twice")
        for key in ("faults", "mso"):
            if not isinstance(entry[key], list) or not all(isinstance(x, str) for x in entry[key]):
                raise DesignError(f"{p}: residual {name}: {key!r} must be a list of names")
        names.append(name)
        signatures[name] = frozenset(str(f) for f in entry["faults"])
        constraints[name] = frozenset(str(c) for c in entry["mso"])
        blind[name] = {
            str(f): tuple(str(c) for c in cs) for f, cs in entry.get("blind", {}).items()
        }
    if not names:
        raise DesignError(f"{p}: the design has no residuals: the service would never decide")
    if len(set(faults)) != len(faults):
        raise DesignError(f"{p}: a fault is listed twice in 'faults'")
    if len(names) > 16:
        raise DesignError(f"{p}: {len(names)} residuals; {Message.GW_ALARM} carries at most 16")
    return DiagnosisDesign(tuple(names), faults, signatures, constraints, str(p), blind)


@dataclass(frozen=True)
class ResidualCalibration:
    """Healthy statistics of one residual's window mean and its CUSUM parameters."""

    mean: float
    sigma: float  # long-run standard deviation of the window mean
    delta: float  # change to detect, in units of sigma (eq. 4.9's (μ1 − μ0)/σ)
    threshold: float  # in eq. 4.9 units
    unit: str = ""
    deadband: float = 0.0  # |mean shift| explained by sensor quantisation (residual unit)

    def standardise(self, window_mean: float) -> float:
        """z = sign(d) max(0, |d| − deadband)/σ with d = window mean − μ0."""
        d = window_mean - self.mean
        excess = max(0.0, abs(d) - self.deadband)
        return excess / self.sigma if d >= 0 else -excess / self.sigma

    @property
    def min_detectable_change(self) -> float:
        """δ·σ in the residual's unit."""
        return self.delta * self.sigma


@dataclass(frozen=True)
class Calibration:
    """CUSUM parameters per residual plus the window they were estimated for."""

    window: int  # samples per decision window
    mtbfa_hours: float
    residuals: dict[str, ResidualCalibration] = field(default_factory=dict)
    source: str = ""


#: The longest decision window a calibration may give (10 s of 1 ms samples): a longer one
#: decides too seldom to diagnose anything (a window of 10⁹ samples never decides).
MAX_WINDOW = 10_000
_RESIDUAL_FIELDS = ("mean", "sigma", "delta", "threshold")
_OPTIONAL_FIELDS = ("unit", "deadband")


def _number(p: Path, where: str, value: object) -> float:
    """``value`` as a finite float, else a :class:`DesignError` naming ``p`` and ``where``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DesignError(f"{p}: {where} must be a number, not {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise DesignError(f"{p}: {where} = {value!r} is not finite: it would never decide")
    return number


def load_calibration(path: str | Path | None = None) -> Calibration:
    """Load a calibration TOML file (``pywinch calibrate -o``); every field is checked
    (type, finiteness, range) and a :class:`DesignError` names the file, the key and the
    problem."""
    p = Path(path) if path is not None else default_calibration_path()
    try:
        data = load_toml(p, "calibration file", " (make one with pywinch calibrate)")
    except TextFileError as exc:
        raise DesignError(str(exc)) from None
    for key in ("window", "mtbfa_hours", "residuals"):
        if key not in data:
            raise DesignError(
                f"{p}: malformed calibration: no {key!r} (make one with pywinch calibrate)"
            )
    window = data["window"]
    if isinstance(window, bool) or not isinstance(window, int):
        raise DesignError(f"{p}: window must be a whole number of samples, not {window!r}")
    if not 5 <= window <= MAX_WINDOW:
        raise DesignError(f"{p}: window = {window} samples is outside 5..{MAX_WINDOW}")
    hours = _number(p, "mtbfa_hours", data["mtbfa_hours"])
    if not hours > 0:
        raise DesignError(f"{p}: mtbfa_hours must be > 0, not {hours:g}")
    table = data["residuals"]
    if not isinstance(table, dict) or not table:
        raise DesignError(f"{p}: [residuals] must be a table with one [residuals.rN] a residual")
    residuals: dict[str, ResidualCalibration] = {}
    for name, v in table.items():
        where = f"[residuals.{name}]"
        if not isinstance(v, dict):
            raise DesignError(f"{p}: {where} must be a table of {', '.join(_RESIDUAL_FIELDS)}")
        missing = [k for k in _RESIDUAL_FIELDS if k not in v]
        if missing:
            raise DesignError(f"{p}: malformed calibration: {where} lacks {', '.join(missing)}")
        unknown = sorted(set(v) - set(_RESIDUAL_FIELDS) - set(_OPTIONAL_FIELDS))
        if unknown:
            raise DesignError(f"{p}: {where}: unknown key(s) {', '.join(unknown)}")
        mean, sigma, delta, threshold = (_number(p, f"{where} {k}", v[k]) for k in _RESIDUAL_FIELDS)
        deadband = _number(p, f"{where} deadband", v.get("deadband", 0.0))
        unit = v.get("unit", "")
        if not isinstance(unit, str):
            raise DesignError(f"{p}: {where} unit must be a string, not {unit!r}")
        if not (sigma > 0 and delta > 0 and threshold > 0):
            raise DesignError(f"{p}: residual {name}: sigma, delta, threshold must be > 0")
        if not deadband >= 0:
            raise DesignError(f"{p}: residual {name}: deadband must be >= 0")
        residuals[str(name)] = ResidualCalibration(mean, sigma, delta, threshold, unit, deadband)
    return Calibration(window, hours, residuals, str(p))
