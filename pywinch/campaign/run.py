"""One campaign case in memory: the C++ plant node → its frames → a DiagnosisSession.

No log file is written: the node's frames (the ones ``pywinch simulate`` would write, fault
injection frames included) go as arrays into the same offline replay the ``pywinch replay``
command uses (:func:`pywinch.diagnosis.replay.replay_arrays`, the numpy fast path; a run
the fast path cannot take, such as a payload change, goes frame by frame). The session
starts with the model at the case's payload, as a service configured for that winch does.

:func:`run_case` returns a :class:`CaseResult` as a plain dict (small, picklable, JSON):
detected?, detection delay, the first and final isolation outcome and candidate set, the
leading candidate, its confidence and its size estimate (and, when the leading candidate
is the true fault, that estimate against the injected size: ``size``), the false alarms
with their times, frame counts, and per residual its healthy margin (largest CUSUM /
threshold before the onset, upcrossings of 1/4, 1/2, 3/4 of the threshold) and its firing
time.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from functools import cache
from typing import Any

import numpy as np

from pywinch.campaign.spec import Case
from pywinch.contract import FRAME_IDS, Message, Signal
from pywinch.dbc import default_dbc
from pywinch.diagnosis.alarms import AlarmEvent
from pywinch.diagnosis.design import Calibration, DiagnosisDesign, load_calibration, load_design
from pywinch.diagnosis.detection import WindowResult
from pywinch.diagnosis.estimation import NOMINAL
from pywinch.diagnosis.isolation import Isolation
from pywinch.diagnosis.model import WinchModel, nominal_model
from pywinch.diagnosis.pipeline import shipped_sensitivity
from pywinch.diagnosis.replay import ReplayResult, replay, replay_arrays
from pywinch.diagnosis.session import DiagnosisSession, Frame
from pywinch.hil import build_node, node_frame_arrays
from pywinch.logs.arrays import FrameArrays
from pywinch.structure.conditions import not_visible

__all__ = ["LEVELS", "isolation_record", "run_case", "size_record", "true_size"]

#: Fractions of a residual's threshold whose upcrossings are counted (the healthy margin).
LEVELS = (0.25, 0.5, 0.75)
_ALARM_KINDS = ("raised", "updated")


@cache
def _design() -> tuple[DiagnosisDesign, Calibration]:
    return load_design(), load_calibration()


def _jsonable(value: Any) -> Any:
    """Dataclasses, mappings, tuples and numpy scalars as JSON values."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        items = sorted(value) if isinstance(value, set | frozenset) else value
        return [_jsonable(v) for v in items]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def isolation_record(iso: Isolation) -> dict[str, Any]:
    """What the session reports in an isolation: outcome, candidate set, and the ranking's
    leading candidate, its confidence and its size estimate (the JSON alarm record's
    fields, :meth:`Isolation.ranking_record`; None where the isolation has none)."""
    return {
        "outcome": iso.outcome_name,
        "candidates": list(iso.candidates),
        **_jsonable(iso.ranking_record()),
    }


def true_size(case: Case, model: WinchModel) -> float | None:
    """The injected fault's size in its sensitivity-table unit (θ: what the estimate
    estimates), signed; None for a healthy case. ``set``: value − the model's nominal
    (0 where the parameter has none), ``offset``: value, ``scale``: (value − 1) × nominal
    for a parameter with a nominal (b_friction), else the loss 1 − value (C_k, A_w)."""
    if case.fault is None:
        return None
    param = NOMINAL.get(case.fault)
    nominal = float(getattr(model, param)) if param is not None else None
    if case.mode == "set":
        return case.value - (nominal or 0.0)
    if case.mode == "offset":
        return case.value
    if nominal is not None:
        return (case.value - 1.0) * nominal
    return 1.0 - case.value


def size_record(case: Case, iso: Isolation) -> dict[str, Any] | None:
    """The final size estimate against the truth, both in θ's unit: ``truth``,
    ``estimate``, ``two_sigma`` and the relative ``error`` (estimate − truth) / |truth|.
    None when the leading candidate is not the true fault or has no estimate."""
    est = iso.estimate
    if case.fault is None or iso.leading != case.fault or est is None or not est.estimated:
        return None
    truth = true_size(case, nominal_model({"m_pl": case.payload_kg}))
    scale = shipped_sensitivity().faults[case.fault].report_scale
    value, two_sigma = est.value / scale, est.two_sigma / scale
    if truth is None or truth == 0 or not np.isfinite(value):
        return None
    return {
        "truth": truth,
        "estimate": value,
        "two_sigma": two_sigma if np.isfinite(two_sigma) else None,
        "error": (value - truth) / abs(truth),
    }


def _node_arrays(case: Case) -> tuple[FrameArrays, list[Frame] | None, float]:
    """The case's frames as arrays (classical frames only), and the plant's wall time."""
    started = time.perf_counter()
    node = build_node(case.scenario())
    ticks = round(case.duration / node.tick_s)
    fa = node_frame_arrays(node, ticks, True)
    return fa, None, time.perf_counter() - started


#: Less shaft rotation than this after the onset [rad of θ_r] is standstill: no ball has
#: rolled over a race defect and no viscous torque acted (conditions.CONDITIONS).
STANDSTILL_RAD = 2.0 * np.pi


def shaft_travel(fa: FrameArrays, since: float) -> float:
    """The range of the rotor encoder's θ_r [rad] in the frames at or after ``since``."""
    msg = default_dbc().get_message_by_frame_id(FRAME_IDS[Message.DRIVE_ROTOR_ENCODER])
    sig = msg.get_signal_by_name(Signal.theta_r)
    sel = (fa.frame_id == msg.frame_id) & (fa.time >= since)
    if not np.any(sel):
        return 0.0
    raw = (fa.payload[sel] & np.uint64(0xFFFFFFFF)).astype(np.int64)
    raw = np.where(raw >= 1 << 31, raw - (1 << 32), raw)  # theta_r: signed 32 bits at bit 0
    theta = raw * float(sig.scale) + float(sig.offset)
    return float(theta.max() - theta.min())


def _not_visible(case: Case, fa: FrameArrays) -> list[str]:
    """The design's conditions in which no residual sees ``case``'s fault that held for the
    whole time after its onset (only standstill is told from the frames)."""
    if case.fault is None:
        return []
    design, _ = _design()
    dark = not_visible(design.faults, design.signatures, design.blind).get(case.fault, [])
    if "standstill" in dark and shaft_travel(fa, case.onset) < STANDSTILL_RAD:
        return ["standstill"]
    return []


def _as_frames(fa: FrameArrays) -> list[Frame]:
    out: list[Frame] = []
    for t, fid, n, pay in zip(
        fa.time.tolist(), fa.frame_id.tolist(), fa.length.tolist(), fa.payload.tolist(), strict=True
    ):
        out.append((t, fid, int(pay).to_bytes(8, "little")[:n]))
    return out


def _diagnose(case: Case, fa: FrameArrays) -> ReplayResult:
    design, calibration = _design()
    session = DiagnosisSession(
        default_dbc(),
        design,
        calibration,
        nominal_model({"m_pl": case.payload_kg}),
        record=True,
    )
    result = replay_arrays(session, fa)
    if result is None:  # not a clean single-payload run: the frame-by-frame path
        result = replay(session, _as_frames(fa), fast=False)
    return result


def _crossings(values: Sequence[float], level: float) -> int:
    """Upcrossings of ``level`` (a CUSUM restarting below it and rising above again)."""
    above = np.asarray(values) > level
    if not len(above):
        return 0
    return int(above[0]) + int(np.count_nonzero(above[1:] & ~above[:-1]))


def _residual_stats(
    windows: Sequence[WindowResult], thresholds: Mapping[str, float], until: float
) -> dict[str, dict[str, Any]]:
    """Per residual, over the healthy part (windows ending before ``until``): the largest
    CUSUM / threshold and |z|, and the upcrossings of each level of :data:`LEVELS`."""
    out: dict[str, dict[str, Any]] = {}
    healthy = [w for w in windows if w.time <= until]
    for r, h in thresholds.items():
        ratio = [w.cusum[r] / h for w in healthy if r in w.cusum]
        z = [abs(w.features[r]) for w in healthy if r in w.features]
        out[r] = {
            "max_cusum_ratio": max(ratio) if ratio else None,
            "max_abs_z": max(z) if z else None,
            "windows": len(ratio),
            "crossings": {f"{lv:g}": _crossings(ratio, lv) for lv in LEVELS},
        }
    return out


def _alarm(ev: AlarmEvent) -> dict[str, Any]:
    return {
        "time": round(ev.time, 6),
        "event": ev.kind,
        "residuals": list(ev.residuals),
        **isolation_record(ev.isolation),
    }


def run_case(case: Case) -> dict[str, Any]:
    """Simulate and diagnose one case; its :class:`CaseResult`-shaped record (see the
    module docstring). Raises on a scenario the core refuses (the executor reports it)."""
    fa, _, plant_s = _node_arrays(case)
    started = time.perf_counter()
    result = _diagnose(case, fa)
    diag_s = time.perf_counter() - started
    diag = result.session.diag
    onset = case.onset if not case.healthy else float("inf")
    alarms = [e for e in result.events if e.kind in _ALARM_KINDS]
    false_alarms = [e for e in result.events if e.kind == "raised" and e.time < onset]
    after = [e for e in alarms if e.time >= onset]
    first = after[0] if after else None
    final = diag.isolation()
    thresholds = {r: c.threshold for r, c in diag.cusums.items()}
    detections = [{"time": round(d.time, 6), "residual": d.residual} for d in diag.detections]
    st = result.stats
    record: dict[str, Any] = {
        "id": case.id,
        "status": "ok",
        "healthy": case.healthy,
        "fault": case.fault,
        "mode": case.mode,
        "value": case.value,
        "fraction": case.fraction,
        "shape": case.shape,
        "onset": None if case.healthy else case.onset,
        "ramp_time": case.ramp_time,
        "magnitude": case.magnitude,
        "unit": case.unit,
        "profile": case.profile_name,
        "payload_kg": case.payload_kg,
        "depth_m": case.depth_m,
        "seed": case.seed,
        "duration": case.duration,
        "detected": first is not None,
        "detection_time": round(first.time, 6) if first is not None else None,
        "delay": round(first.time - case.onset, 6) if first is not None else None,
        "first": isolation_record(first.isolation) if first is not None else None,
        "final": isolation_record(final) if first is not None else None,
        "not_visible": _not_visible(case, fa),
        "size": size_record(case, final) if first is not None else None,
        "false_alarms": [_alarm(e) for e in false_alarms],
        "alarms": [_alarm(e) for e in alarms],
        "detections": detections,
        "frames": result.frames,
        "samples": result.samples,
        "frames_lost": st.lost,
        "frames_invalid": st.invalid,
        "fast_path": result.fast,
        "residuals": _residual_stats(diag.windows, thresholds, onset),
        "plant_s": round(plant_s, 3),
        "diagnosis_s": round(diag_s, 3),
    }
    return record
