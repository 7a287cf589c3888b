"""Bearing features: what tells a bearing's defect, unbalance and probe bias apart.

Structurally the three faults of a bearing — outer-race defect (f5 / f14), unbalance (f6 /
f15) and a bias of its x or y displacement probe (f7 / f13) — enter the same two force
balances (C20/C21, C38/C39), so every residual pair that sees one sees all three: the fault
signature matrix leaves {f5, f6, f7} and {f13, f14, f15} as groups. Their *time signatures*
differ, and this stage measures them on the bearing's own 1 kHz residual pair
z = r_x + j r_y (r20 + j r21 for bearing 1, r38 + j r39 for bearing 2; newtons: the force
the healthy model does not explain), in the angle domain of the bearing's shaft θ (θ_r for
bearing 1, θ_d for bearing 2):

- **unbalance** is a force rotating with the shaft, F_u e^{j(θ + φ)}: the **1× component**
  ``one_x`` = |b| of the least-squares fit z ≈ a + b e^{jθ};
- **probe bias** is a constant offset of the measured displacement, seen through the contact
  stiffness as a constant force: the **mean** ``mean`` = |a| of the same fit (fitted jointly,
  so that a window that is not a whole number of revolutions does not leak one into the
  other);
- **outer-race defect** is a dent fixed in space that every ball hits: an impact train at the
  ball-pass frequency BPFO = N_b k_cage f_shaft (the cage turns at k_cage of the inner race,
  eq. 3.15). ``ball_pass`` is the RMS of harmonics 3..16 of the **ball-pass-synchronous
  average** of z − a − b e^{jθ} over the phase N_b k_cage θ (64 bins). Harmonics 1-2 are
  left out: the healthy bearing's four balls already modulate the contact stiffness at the
  ball pass (docs/design/issue12-plan.md §4). The average is location-free: where the dent
  is only changes the phases.

A window closes when it holds at least ``MIN_BALL_PASSES`` ball passes and ``MIN_REVOLUTIONS``
shaft revolutions, all of its samples good (no LOST or FILLED measurement, no filter
warm-up) and the shaft turning steadily one way (speed within ``MAX_SPEED_CHANGE`` of its
mean). At standstill no window closes, and the group stays a group: the features are not
defined there (``pywinch diagnose --coverage`` says so).

Each hypothesis predicts the two other features as bounded multiples of its own
(:class:`FeatureCalibration`, measured on the plant by ``tools/make_feature_calibration.py``
and shipped as ``pywinch/data/bearing_features.toml``): a window *rejects* a hypothesis when
one feature exceeds ``FLOOR_MARGIN`` times its healthy floor plus ``SAFETY`` times the
largest multiple of the own feature the plant ever produced under that hypothesis. A
hypothesis is rejected by the stage only when at least ``MIN_REJECTING`` closed windows
since the detection and at least half of them reject it; otherwise it stays in the
candidate set. A feature never *confirms* a hypothesis alone; it
only removes the ones it contradicts (isolation never claims more than the evidence).
"""

from __future__ import annotations

import math
import tomllib
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pywinch.errors import Error

__all__ = [
    "BEARINGS",
    "HYPOTHESES",
    "BearingFeatureStage",
    "BearingSpec",
    "DefectSize",
    "FeatureCalibration",
    "FeatureCalibrationError",
    "FeatureVerdict",
    "FeatureWindow",
    "SizeRelation",
    "load_feature_calibration",
    "window_features",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

FEATURES = ("one_x", "mean", "ball_pass")
HYPOTHESES = ("defect", "unbalance", "bias")
OWN_FEATURE = {"defect": "ball_pass", "unbalance": "one_x", "bias": "mean"}

MIN_BALL_PASSES = 4.0
MIN_REVOLUTIONS = 1.0
MIN_WINDOW_S = 0.5
MAX_WINDOW_S = 6.0
MAX_SPEED_CHANGE = 0.25  # |ω − ω̄| / |ω̄| over the window's quarters
TSA_BINS = 64
HARMONICS = (3, 16)
SAFETY = 3.0  # widening of the plant-measured ratio bounds
FLOOR_MARGIN = 2.0  # a feature within this many healthy floors is noise
MIN_REJECTING = 2
SCHEMA = "pywinch-bearing-features"
SCHEMA_VERSION = 1


class FeatureCalibrationError(Error):
    """The bearing-feature calibration file is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class BearingSpec:
    """One bearing: its residual pair, its shaft angle and its three faults."""

    name: str
    x_residual: str
    y_residual: str
    shaft: str  # the measurement of the shaft angle [rad], cumulative
    faults: Mapping[str, str]  # hypothesis -> fault id

    def fault_of(self, hypothesis: str) -> str:
        """The fault id of a hypothesis (``defect``, ``unbalance``, ``bias``)."""
        return self.faults[hypothesis]

    def hypothesis_of(self, fault: str) -> str | None:
        """The hypothesis a fault id stands for on this bearing (None: not this bearing's)."""
        for h, f in self.faults.items():
            if f == fault:
                return h
        return None


BEARINGS: tuple[BearingSpec, ...] = (
    BearingSpec(
        "bearing1", "r20", "r21", "theta_r", {"defect": "f5", "unbalance": "f6", "bias": "f7"}
    ),
    BearingSpec(
        "bearing2", "r38", "r39", "theta_d", {"defect": "f14", "unbalance": "f15", "bias": "f13"}
    ),
)


@dataclass(frozen=True)
class FeatureWindow:
    """The features of one closed window of a bearing [N], with its extent."""

    bearing: str
    time: float  # the window's last sample
    duration: float  # [s]
    revolutions: float
    ball_passes: float
    one_x: float
    mean: float
    ball_pass: float

    def feature(self, name: str) -> float:
        """A feature by name (``one_x``, ``mean``, ``ball_pass``)."""
        return float(getattr(self, name))


def window_features(
    r_x: FloatArray, r_y: FloatArray, theta: FloatArray, n_b: int, k_cage: float
) -> tuple[float, float, float]:
    """(one_x, mean, ball_pass) [N] of one window of a bearing's residual pair.

    ``theta``: the shaft angle [rad] at every sample (cumulative, any direction).
    """
    z = r_x + 1j * r_y
    rot = np.exp(1j * theta)
    # least squares z ≈ a + b e^{jθ}: the 2x2 normal equations
    n = float(len(z))
    s = rot.sum()
    gram = np.array([[n, s], [np.conj(s), n]])
    rhs = np.array([z.sum(), (np.conj(rot) * z).sum()])
    try:
        a, b = np.linalg.solve(gram, rhs)
    except np.linalg.LinAlgError:  # not a single distinct angle: no window
        return math.nan, math.nan, math.nan
    rest = z - a - b * rot
    phase = np.mod(n_b * k_cage * (theta - theta[0]), 2.0 * math.pi)
    index = np.minimum((phase * (TSA_BINS / (2.0 * math.pi))).astype(np.int64), TSA_BINS - 1)
    counts = np.bincount(index, minlength=TSA_BINS)
    if counts.min() == 0:
        return float(abs(b)), float(abs(a)), math.nan
    avg = (
        np.bincount(index, weights=rest.real, minlength=TSA_BINS)
        + 1j * np.bincount(index, weights=rest.imag, minlength=TSA_BINS)
    ) / counts
    spectrum = np.fft.fft(avg) / TSA_BINS
    lo, hi = HARMONICS
    power = np.sum(np.abs(spectrum[lo : hi + 1]) ** 2) + np.sum(
        np.abs(spectrum[TSA_BINS - hi : TSA_BINS - lo + 1]) ** 2
    )
    return float(abs(b)), float(abs(a)), float(math.sqrt(power))


@dataclass(frozen=True)
class HypothesisBounds:
    """What a hypothesis does to the other features: the largest multiple of its own
    feature the plant produced under it (over sizes, speeds and payloads)."""

    high: Mapping[str, float]  # feature -> largest multiple


@dataclass(frozen=True)
class SizeRelation:
    """A bearing's outer-race defect size from its ball-pass feature, measured on the
    plant: ``ball_pass = gain · L_d^power · |Ω|^speed_power`` (L_d [mm], Ω the shaft
    speed [rev/s]); ``rel_sigma`` the rms relative error of the size one window gives,
    over the calibration's operating points and sizes."""

    gain: float
    power: float
    speed_power: float
    rel_sigma: float

    def size(self, ball_pass: float, speed: float) -> float:
        """L_d [mm] of a window with feature ``ball_pass`` [N] at shaft ``speed`` [rev/s]."""
        return float((ball_pass / (self.gain * abs(speed) ** self.speed_power)) ** (1 / self.power))


@dataclass(frozen=True)
class DefectSize:
    """A race defect's size [mm] now from the feature windows since the detection: the
    line through the windows' sizes at the latest window, ± 2σ (the calibration's
    relative error, systematic: not reduced by averaging), and its trend per minute
    (NaN with fewer than three windows)."""

    fault: str
    value: float
    two_sigma: float
    trend_per_min: float
    trend_two_sigma: float
    windows: int


@dataclass(frozen=True)
class FeatureCalibration:
    """Healthy floors and per-hypothesis ratio bounds of every bearing (from the plant),
    and each bearing's defect-size relation (absent in older files)."""

    floors: Mapping[str, Mapping[str, float]]  # bearing -> feature -> healthy max [N]
    bounds: Mapping[str, Mapping[str, HypothesisBounds]]  # bearing -> hypothesis -> bounds
    source: str = ""
    sizes: Mapping[str, SizeRelation] = field(default_factory=dict)  # bearing -> relation

    def rejects(self, bearing: str, hypothesis: str, w: FeatureWindow) -> str | None:
        """Why window ``w`` contradicts ``hypothesis`` on ``bearing`` (None: it does not)."""
        floor = self.floors[bearing]
        bounds = self.bounds[bearing][hypothesis]
        own_name = OWN_FEATURE[hypothesis]
        own = w.feature(own_name)
        for k in FEATURES:
            if k == own_name:
                continue
            value = w.feature(k)
            limit = FLOOR_MARGIN * floor[k] + SAFETY * bounds.high[k] * own
            if value > limit:
                return f"{k} {value:.3g} N > {limit:.3g} N (largest under {hypothesis})"
        return None


@dataclass(frozen=True)
class FeatureVerdict:
    """The features' word on one candidate fault."""

    fault: str
    bearing: str
    hypothesis: str
    windows: int  # closed windows considered
    rejecting: int  # of them, contradicting the hypothesis
    reason: str = ""  # the last rejecting window's reason

    @property
    def rejected(self) -> bool:
        """Rejected by enough windows (``MIN_REJECTING`` and at least half)."""
        return self.rejecting >= MIN_REJECTING and 2 * self.rejecting >= self.windows


@dataclass
class _Buffer:
    r_x: list[FloatArray] = field(default_factory=list)
    r_y: list[FloatArray] = field(default_factory=list)
    theta: list[FloatArray] = field(default_factory=list)
    time: list[FloatArray] = field(default_factory=list)
    samples: int = 0

    def clear(self) -> None:
        self.r_x.clear()
        self.r_y.clear()
        self.theta.clear()
        self.time.clear()
        self.samples = 0


class BearingFeatureStage:
    """Residual blocks (with the shaft angles) → closed feature windows per bearing."""

    def __init__(
        self,
        residuals: Sequence[str],
        n_b: int,
        k_cage: float,
        dt: float,
        settling: Mapping[str, float],
        calibration: FeatureCalibration | None = None,
        keep: int = 64,
    ) -> None:
        """``residuals``: the residuals the service computes (a bearing is watched when both
        of its pair are among them); ``settling``: each residual's filter settling time [s]
        (samples after a restart are not used)."""
        self.bearings = [
            b for b in BEARINGS if b.x_residual in residuals and b.y_residual in residuals
        ]
        self.n_b = n_b
        self.k_cage = k_cage
        self.dt = dt
        self.calibration = calibration
        self._settle = {
            b.name: max(
                round(settling.get(b.x_residual, 0.0) / dt),
                round(settling.get(b.y_residual, 0.0) / dt),
            )
            for b in self.bearings
        }
        self._skip = {b.name: 0 for b in self.bearings}
        self._buffers = {b.name: _Buffer() for b in self.bearings}
        self.windows: dict[str, deque[FeatureWindow]] = {
            b.name: deque(maxlen=keep) for b in self.bearings
        }

    def faults(self) -> frozenset[str]:
        """The faults the watched bearings' features speak for."""
        return frozenset(f for b in self.bearings for f in b.faults.values())

    def push(
        self,
        time: FloatArray,
        values: Mapping[str, FloatArray],
        bad: Mapping[str, BoolArray],
        restarted: Iterable[str],
        meas: Mapping[str, FloatArray],
    ) -> list[FeatureWindow]:
        """One run of samples (a residual block and its decoded measurements)."""
        out: list[FeatureWindow] = []
        restarted = frozenset(restarted)
        for b in self.bearings:
            if b.shaft not in meas:
                continue
            if restarted & {b.x_residual, b.y_residual}:
                self._buffers[b.name].clear()
                self._skip[b.name] = self._settle[b.name]
            out += self._push_bearing(
                b,
                time,
                values[b.x_residual],
                values[b.y_residual],
                bad[b.x_residual] | bad[b.y_residual],
                meas[b.shaft],
            )
        return out

    def _push_bearing(
        self,
        b: BearingSpec,
        time: FloatArray,
        r_x: FloatArray,
        r_y: FloatArray,
        bad: BoolArray,
        theta: FloatArray,
    ) -> list[FeatureWindow]:
        out: list[FeatureWindow] = []
        buf = self._buffers[b.name]
        bad = bad | ~np.isfinite(r_x) | ~np.isfinite(r_y) | ~np.isfinite(theta)
        start = 0
        n = len(time)
        while start < n:
            skip = self._skip[b.name]
            if skip:
                step = min(skip, n - start)
                self._skip[b.name] -= step
                start += step
                continue
            bad_at = np.flatnonzero(bad[start:])
            stop = start + int(bad_at[0]) if len(bad_at) else n
            if stop > start:
                out += self._append(
                    b, buf, time[start:stop], r_x[start:stop], r_y[start:stop], theta[start:stop]
                )
            if stop < n:  # a bad sample: the window in progress is lost
                buf.clear()
                stop += 1
            start = stop
        return out

    def _append(
        self,
        b: BearingSpec,
        buf: _Buffer,
        time: FloatArray,
        r_x: FloatArray,
        r_y: FloatArray,
        theta: FloatArray,
    ) -> list[FeatureWindow]:
        out: list[FeatureWindow] = []
        per_rev = self.n_b * self.k_cage  # ball passes per shaft revolution
        k = 0
        n = len(time)
        while k < n:
            theta0 = float(theta[k]) if buf.samples == 0 else float(buf.theta[0][0])
            # samples needed for the window's minimum extent, or the rest of the run
            turned = np.abs(theta[k:] - theta0) / (2.0 * math.pi)
            need_rev = max(MIN_REVOLUTIONS, MIN_BALL_PASSES / per_rev)
            enough = np.flatnonzero(turned >= need_rev)
            min_samples = round(MIN_WINDOW_S / self.dt)
            if len(enough):
                end = k + int(enough[0]) + 1
                end = max(end, k + max(0, min_samples - buf.samples))
            else:
                end = n
            end = min(end, n)
            max_samples = round(MAX_WINDOW_S / self.dt)
            take = min(end - k, max_samples - buf.samples)
            buf.r_x.append(r_x[k : k + take])
            buf.r_y.append(r_y[k : k + take])
            buf.theta.append(theta[k : k + take])
            buf.time.append(time[k : k + take])
            buf.samples += take
            k += take
            th = np.concatenate(buf.theta)
            revolutions = abs(float(th[-1] - th[0])) / (2.0 * math.pi)
            complete = revolutions >= need_rev and buf.samples >= min_samples
            if complete:
                w = self._close(b, buf, th, revolutions)
                if w is not None:
                    out.append(w)
                    self.windows[b.name].append(w)
                buf.clear()
            elif buf.samples >= max_samples:  # too slow to be evaluable: start again
                buf.clear()
        return out

    def _close(
        self, b: BearingSpec, buf: _Buffer, theta: FloatArray, revolutions: float
    ) -> FeatureWindow | None:
        n = len(theta)
        quarter = n // 4
        if quarter < 2:
            return None
        speeds = [
            (float(theta[(q + 1) * quarter - 1]) - float(theta[q * quarter])) / (quarter - 1)
            for q in range(4)
        ]
        mean_speed = sum(speeds) / 4.0
        if mean_speed == 0.0 or any(
            s * mean_speed <= 0.0 or abs(s - mean_speed) > MAX_SPEED_CHANGE * abs(mean_speed)
            for s in speeds
        ):
            return None  # reversing or accelerating: not a steady window
        time = np.concatenate(buf.time)
        one_x, mean, ball_pass = window_features(
            np.concatenate(buf.r_x), np.concatenate(buf.r_y), theta, self.n_b, self.k_cage
        )
        if not (math.isfinite(one_x) and math.isfinite(mean) and math.isfinite(ball_pass)):
            return None
        return FeatureWindow(
            b.name,
            float(time[-1]),
            float(time[-1] - time[0]) + self.dt,
            revolutions,
            revolutions * self.n_b * self.k_cage,
            one_x,
            mean,
            ball_pass,
        )

    def verdicts(
        self, candidates: Iterable[str], since: float, until: float = math.inf
    ) -> list[FeatureVerdict]:
        """The features' word on every candidate fault of a watched bearing, from the
        windows that start after ``since`` (the change time of the detection) and close by
        ``until``."""
        out: list[FeatureVerdict] = []
        cal = self.calibration
        candidates = tuple(candidates)
        for b in self.bearings:
            windows = [
                w for w in self.windows[b.name] if w.time - w.duration >= since and w.time <= until
            ]
            for fault in candidates:
                h = b.hypothesis_of(fault)
                if h is None:
                    continue
                rejecting = 0
                reason = ""
                if cal is not None:
                    for w in windows:
                        why = cal.rejects(b.name, h, w)
                        if why is not None:
                            rejecting += 1
                            reason = why
                out.append(FeatureVerdict(fault, b.name, h, len(windows), rejecting, reason))
        return out

    def defect_sizes(
        self, candidates: Iterable[str], since: float, until: float = math.inf
    ) -> dict[str, DefectSize]:
        """The size of every candidate race defect of a watched bearing, from the windows
        that start after ``since`` and close by ``until`` whose ball-pass feature is above
        ``FLOOR_MARGIN`` healthy floors (none: no size)."""
        cal = self.calibration
        out: dict[str, DefectSize] = {}
        if cal is None:
            return out
        candidates = tuple(candidates)
        for b in self.bearings:
            fault = b.fault_of("defect")
            relation = cal.sizes.get(b.name)
            if fault not in candidates or relation is None:
                continue
            floor = FLOOR_MARGIN * cal.floors[b.name]["ball_pass"]
            rows = [
                (w.time, relation.size(w.ball_pass, w.revolutions / w.duration))
                for w in self.windows[b.name]
                if w.time - w.duration >= since and w.time <= until and w.ball_pass > floor
            ]
            if not rows:
                continue
            t = np.array([r[0] for r in rows])
            v = np.array([r[1] for r in rows])
            trend = trend_2s = math.nan
            value = float(v.mean())
            if len(rows) >= 3 and float(np.ptp(t)) > 0.0:
                tc = t - t.mean()
                slope = float((tc * (v - v.mean())).sum() / (tc * tc).sum())
                rest = v - v.mean() - slope * tc
                var = float((rest * rest).sum()) / (len(rows) - 2) / float((tc * tc).sum())
                value = float(v.mean() + slope * tc[-1])
                trend, trend_2s = 60.0 * slope, 120.0 * math.sqrt(var)
            out[fault] = DefectSize(
                fault, value, 2.0 * relation.rel_sigma * value, trend, trend_2s, len(rows)
            )
        return out

    def reset(self) -> None:
        """Forget the windows in progress (after a discontinuity)."""
        for buf in self._buffers.values():
            buf.clear()


# ---- the calibration file ----------------------------------------------------------------
def _number(where: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise FeatureCalibrationError(f"{where}: expected a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x) or x < 0.0:
        raise FeatureCalibrationError(f"{where}: expected a finite number >= 0, got {value!r}")
    return x


def parse_feature_calibration(doc: Mapping[str, object], source: str) -> FeatureCalibration:
    """A feature calibration from its TOML document (validated)."""
    if doc.get("schema") != SCHEMA or doc.get("schema_version") != SCHEMA_VERSION:
        raise FeatureCalibrationError(f"{source}: not a {SCHEMA} file of version {SCHEMA_VERSION}")
    floors: dict[str, dict[str, float]] = {}
    bounds: dict[str, dict[str, HypothesisBounds]] = {}
    for b in BEARINGS:
        section = doc.get(b.name)
        if not isinstance(section, Mapping):
            raise FeatureCalibrationError(f"{source}: no [{b.name}] table")
        floor = section.get("floor")
        if not isinstance(floor, Mapping):
            raise FeatureCalibrationError(f"{source}: no [{b.name}.floor] table")
        floors[b.name] = {
            k: _number(f"{source}: {b.name}.floor.{k}", floor.get(k)) for k in FEATURES
        }
        bounds[b.name] = {}
        for h in HYPOTHESES:
            hb = section.get(h)
            if not isinstance(hb, Mapping):
                raise FeatureCalibrationError(f"{source}: no [{b.name}.{h}] table")
            high = {
                k: _number(f"{source}: {b.name}.{h}.high_{k}", hb.get(f"high_{k}"))
                for k in FEATURES
                if k != OWN_FEATURE[h]
            }
            bounds[b.name][h] = HypothesisBounds(high)
    sizes: dict[str, SizeRelation] = {}
    for b in BEARINGS:
        defect = doc[b.name]["defect"]  # type: ignore[index]
        keys = ("size_gain", "size_power", "size_speed_power", "size_rel_sigma")
        if not any(k in defect for k in keys):
            continue
        where = f"{source}: {b.name}.defect"
        values = [defect.get(k) for k in keys]
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            raise FeatureCalibrationError(f"{where}: {', '.join(keys)} must all be numbers")
        gain, power, speed_power, rel = (float(v) for v in values)
        if gain <= 0.0 or power <= 0.0 or rel < 0.0:
            raise FeatureCalibrationError(f"{where}: size_gain and size_power must be > 0")
        sizes[b.name] = SizeRelation(gain, power, speed_power, rel)
    return FeatureCalibration(floors, bounds, source, sizes)


def load_feature_calibration(path: str | Path | None = None) -> FeatureCalibration:
    """The shipped bearing-feature calibration, or the one at ``path``."""
    if path is None:
        ref = resources.files("pywinch.data").joinpath("bearing_features.toml")
        source = "pywinch/data/bearing_features.toml"
        text = ref.read_text(encoding="utf-8")
    else:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise FeatureCalibrationError(f"{source}: cannot read: {exc.strerror}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FeatureCalibrationError(f"{source}: not TOML: {exc}") from None
    return parse_feature_calibration(doc, source)
