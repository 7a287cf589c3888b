"""Diagnostic metrics of a campaign, after the families of the DX Competition.

The definitions are ours, named after those of the DXC framework (Kurtoglu et al., PHM
2008/2009: detection, false alarms, time to detect, isolation accuracy, ambiguity, a
confusion matrix); docs/diagnosis.md states each one. Inputs are the case records of
:mod:`pywinch.campaign.run` (failed cases are counted, never scored).

- *visibility*: a fault case whose fault no residual of the design sees in the condition
  that held for its whole time after the onset (the design's ``not_visible``: viscous
  friction and race defects at standstill, the shaft turning less than a revolution) is
  counted apart and scored for neither detection nor isolation; false alarms before its
  onset still count.
- *detection*: a fault case is detected when an alarm is raised or updated at or after
  the onset; the detection rate of a group (full / third / tenth steps, ramps) is detected
  / cases, and a fault "is detected" in a group when every case of it there is.
- *false alarm*: an alarm raised in a healthy case, or before the onset in a fault case;
  counted per healthy hour (healthy cases plus the pre-onset time of fault cases). While an
  alarm stays latched (a campaign never acknowledges), further firings add none, so a case
  counts at most one false alarm: with zero observed, the count is exact.
- *zero-FA statistics*: with k false alarms in T hours of a Poisson process, the one-sided
  upper bound on the rate at confidence 1−α is χ²_{1−α, 2k+2} / (2T) (k = 0: −ln α / T),
  so MTBFA ≥ 2T / χ²_{1−α, 2k+2} (k = 0: T / −ln α; 24 h → 8.0 h at 95 %).
- *delay*: detection time − onset (median, 90th percentile).
- *isolation* (over detected fault cases, the final isolation): true fault in the
  reported set; unique and correct (one candidate, the true one); wrong single answer
  (one candidate, another fault: the worst outcome); mean and largest set size; the answer
  for the confusion matrix is the leading candidate when the isolation names one, else
  the single candidate, else ``group`` / ``unexplained``; ``missed`` when not detected.
- *size*: over detected fault cases whose final leading candidate is the true fault and
  carries an estimate, the relative error (θ̂ − θ) / |θ| of the final estimate against the
  injected size (both in the fault's own unit; a ramp's final value is its full size); per
  fault and group: cases estimated, median and largest |error|, the share within ±20 %
  (:data:`SIZE_TOLERANCE`), and how often the truth lies inside θ̂ ± 2σ. The target is met
  for a fault when every estimated full-magnitude step case of it is within the tolerance
  and at least one is estimated.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from pywinch.campaign.spec import CampaignSpec

__all__ = ["answer", "compute_metrics", "group_of", "mtbfa_bound", "rate_bound"]

GROUPS = ("full", "third", "tenth", "ramp", "other")
#: The size target's relative tolerance (issue 12: ±20 % at full magnitude).
SIZE_TOLERANCE = 0.2
_FRACTION_GROUP = {1.0: "full", 0.3333: "third", 0.1: "tenth"}


def rate_bound(false_alarms: int, hours: float, alpha: float) -> float:
    """One-sided upper (1−α) bound on a Poisson false-alarm rate [1/h] after
    ``false_alarms`` in ``hours``: χ²_{1−α, 2k+2} / (2T)."""
    if hours <= 0:
        return math.inf
    if false_alarms == 0:
        return -math.log(alpha) / hours
    from scipy.stats import chi2

    return float(chi2.ppf(1.0 - alpha, 2 * false_alarms + 2)) / (2.0 * hours)


def mtbfa_bound(false_alarms: int, hours: float, alpha: float) -> float:
    """The lower (1−α) bound on the mean time between false alarms [h]."""
    lam = rate_bound(false_alarms, hours, alpha)
    return 1.0 / lam if lam > 0 else math.inf


def group_of(rec: Mapping[str, Any]) -> str:
    """The magnitude group of a fault case: full, third, tenth (steps), ramp, other."""
    if rec.get("shape") == "ramp":
        return "ramp" if abs(float(rec["fraction"]) - 1.0) < 1e-9 else "other"
    frac = float(rec.get("fraction") or 0.0)
    for f, name in _FRACTION_GROUP.items():
        if abs(frac - f) < 1e-3:
            return name
    return "other"


def answer(rec: Mapping[str, Any]) -> str:
    """What the diagnosis answered in a fault case (the confusion matrix's column)."""
    if not rec.get("detected"):
        return "missed"
    final = rec.get("final") or {}
    leading = final.get("leading")
    cands = list(final.get("candidates") or [])
    if isinstance(leading, str) and final.get("outcome") == "isolated":
        return leading
    if len(cands) == 1:
        return str(cands[0])
    if final.get("outcome") == "unexplained" or not cands:
        return "unexplained"
    return "group"


def _stats(values: Sequence[float]) -> dict[str, float | int | None]:
    if not values:
        return {"n": 0, "median": None, "p90": None, "max": None}
    a = np.asarray(values, dtype=float)
    return {
        "n": len(a),
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
    }


def _fault_order(names: Iterable[str]) -> list[str]:
    return sorted(set(names), key=lambda f: int(f[1:]) if f[1:].isdigit() else 99)


def _isolation(cases: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    detected = [r for r in cases if r.get("detected")]
    in_set = unique = wrong = 0
    sizes: list[int] = []
    confidence: list[float] = []
    wrong_ids: list[str] = []
    for r in detected:
        final = r.get("final") or {}
        cands = list(final.get("candidates") or [])
        sizes.append(len(cands))
        if r["fault"] in cands:
            in_set += 1
        if len(cands) == 1 and cands[0] == r["fault"]:
            unique += 1
        if len(cands) == 1 and cands[0] != r["fault"]:
            wrong += 1
            wrong_ids.append(str(r["id"]))
        conf = final.get("confidence")
        if isinstance(conf, int | float):
            confidence.append(float(conf))
    n = len(detected)
    return {
        "detected": n,
        "true_in_set": in_set / n if n else None,
        "unique_correct": unique / n if n else None,
        "wrong_single": wrong,
        "wrong_single_cases": wrong_ids,
        "mean_set_size": float(np.mean(sizes)) if sizes else None,
        "max_set_size": max(sizes) if sizes else None,
        "mean_confidence": float(np.mean(confidence)) if confidence else None,
    }


def _sizes(cases: Sequence[Mapping[str, Any]], tolerance: float) -> dict[str, Any]:
    """Per fault: the final size estimates' relative errors (see the module docstring),
    ``within`` counting those inside ±``tolerance``."""
    out: dict[str, Any] = {}
    for f in _fault_order(r["fault"] for r in cases):
        fc = [r for r in cases if r["fault"] == f and r.get("detected")]
        sizes = [r["size"] for r in fc if r.get("size")]
        err = np.array([abs(float(s["error"])) for s in sizes])
        covered = [
            abs(float(s["estimate"]) - float(s["truth"])) <= float(s["two_sigma"])
            for s in sizes
            if s.get("two_sigma") is not None
        ]
        out[f] = {
            "detected": len(fc),
            "estimated": len(sizes),
            "median_abs_error": float(np.median(err)) if err.size else None,
            "max_abs_error": float(err.max()) if err.size else None,
            "within": int(np.count_nonzero(err <= tolerance)),
            "covered_2sigma": sum(covered),
        }
    return out


def _margins(healthy: Sequence[Mapping[str, Any]], hours: float) -> dict[str, Any]:
    """Per residual: the healthy CUSUM maxima (/ threshold) and upcrossing rates per hour."""
    out: dict[str, Any] = {}
    per: dict[str, list[float]] = defaultdict(list)
    crossings: dict[str, Counter[str]] = defaultdict(Counter)
    for r in healthy:
        for name, st in (r.get("residuals") or {}).items():
            if st.get("max_cusum_ratio") is not None:
                per[name].append(float(st["max_cusum_ratio"]))
            for level, n in (st.get("crossings") or {}).items():
                crossings[name][level] += int(n)
    for name in sorted(per, key=lambda s: int(s[1:]) if s[1:].isdigit() else 0):
        values = per[name]
        out[name] = {
            "max": max(values),
            "p99": float(np.percentile(values, 99)),
            "median": float(np.median(values)),
            "crossings_per_hour": {
                lv: (n / hours if hours > 0 else None) for lv, n in sorted(crossings[name].items())
            },
        }
    return out


def compute_metrics(records: Sequence[Mapping[str, Any]], spec: CampaignSpec) -> dict[str, Any]:
    """The campaign's metrics (a JSON-ready dict; see the module docstring)."""
    ok = [r for r in records if r.get("status") == "ok"]
    failed = [
        {"id": r["id"], "error": r.get("error", "")} for r in records if r.get("status") != "ok"
    ]
    all_faulty = [r for r in ok if not r.get("healthy")]
    # A fault case whose fault no residual can see in the condition that held after its
    # onset (standstill for viscous friction and race defects) is not scored for detection
    # or isolation: it is counted apart, with the alarms it raised anyway.
    hidden = [r for r in all_faulty if r.get("not_visible")]
    faulty = [r for r in all_faulty if not r.get("not_visible")]
    healthy = [r for r in ok if r.get("healthy")]
    healthy_h = sum(float(r["duration"]) for r in healthy) / 3600.0
    pre_onset_h = sum(float(r["onset"]) for r in all_faulty) / 3600.0
    fa_healthy = sum(len(r.get("false_alarms") or []) for r in healthy)
    fa_pre = sum(len(r.get("false_alarms") or []) for r in all_faulty)
    fa_total = fa_healthy + fa_pre
    total_h = healthy_h + pre_onset_h
    faults = _fault_order(r["fault"] for r in faulty)
    size_target = dict(spec.targets.get("size_full") or {})
    tolerance = float(size_target.get("tolerance", SIZE_TOLERANCE))

    by_group: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for r in faulty:
        by_group[group_of(r)].append(r)
    detection: dict[str, Any] = {}
    for g in GROUPS:
        cases = by_group.get(g, [])
        if not cases:
            continue
        per_fault: dict[str, dict[str, Any]] = {}
        for f in _fault_order(r["fault"] for r in cases):
            fc = [r for r in cases if r["fault"] == f]
            det = sum(1 for r in fc if r["detected"])
            per_fault[f] = {"cases": len(fc), "detected": det, "rate": det / len(fc)}
        detected_faults = [f for f, v in per_fault.items() if v["rate"] == 1.0]
        detection[g] = {
            "cases": len(cases),
            "detected": sum(1 for r in cases if r["detected"]),
            "rate": sum(1 for r in cases if r["detected"]) / len(cases),
            "faults": len(per_fault),
            "faults_detected": len(detected_faults),
            "faults_missed": [f for f in per_fault if f not in detected_faults],
            "per_fault": per_fault,
            "delay": _stats([float(r["delay"]) for r in cases if r["detected"]]),
            "delay_per_fault": {
                f: _stats([float(r["delay"]) for r in cases if r["fault"] == f and r["detected"]])
                for f in per_fault
            },
            "isolation": _isolation(cases),
            "size": _sizes(cases, tolerance),
        }

    profiles = sorted({str(r.get("profile")) for r in faulty})
    per_profile = {
        f: {
            p: {
                "cases": sum(1 for r in faulty if r["fault"] == f and str(r.get("profile")) == p),
                "detected": sum(
                    1
                    for r in faulty
                    if r["fault"] == f and str(r.get("profile")) == p and r["detected"]
                ),
            }
            for p in profiles
        }
        for f in faults
    }
    columns = [*faults, "group", "unexplained", "missed"]
    confusion = {f: dict.fromkeys(columns, 0) for f in faults}
    in_set = {f: dict.fromkeys(faults, 0) for f in faults}
    for r in faulty:
        a = answer(r)
        row = confusion[r["fault"]]
        row[a] = row.get(a, 0) + 1
        if r["detected"]:
            for c in (r.get("final") or {}).get("candidates") or []:
                if c in in_set[r["fault"]]:
                    in_set[r["fault"]][c] += 1

    detected_all = [r for r in faulty if r["detected"]]
    estimates = sum(1 for r in detected_all if (r.get("final") or {}).get("estimate"))
    classified = sum(1 for r in faulty if r["detected"] and not r.get("false_alarms"))
    classified += sum(1 for r in healthy if not r.get("false_alarms"))
    sim_h = sum(float(r["duration"]) for r in ok) / 3600.0
    return {
        "cases": len(records),
        "ok": len(ok),
        "failed": failed,
        "fault_cases": len(faulty),
        "healthy_cases": len(healthy),
        "faults": faults,
        "detection": detection,
        "per_profile": {"profiles": profiles, "rows": per_profile},
        "detection_accuracy": classified / len(ok) if ok else None,
        "isolation": _isolation(faulty),
        "confusion": {"columns": columns, "rows": confusion},
        "in_set": {"columns": faults, "rows": in_set},
        "estimates_reported": estimates,
        "not_visible": {
            "cases": len(hidden),
            "detected": sum(1 for r in hidden if r.get("detected")),
            "per_fault": {
                f: {
                    "cases": sum(1 for r in hidden if r["fault"] == f),
                    "detected": sum(1 for r in hidden if r["fault"] == f and r.get("detected")),
                    "conditions": sorted(
                        {c for r in hidden if r["fault"] == f for c in r["not_visible"]}
                    ),
                }
                for f in _fault_order(r["fault"] for r in hidden)
            },
        },
        "false_alarms": {
            "healthy_hours": healthy_h,
            "pre_onset_hours": pre_onset_h,
            "in_healthy": fa_healthy,
            "before_onset": fa_pre,
            "total": fa_total,
            "hours": total_h,
            "rate_per_hour": fa_total / total_h if total_h > 0 else None,
            "bound_95": rate_bound(fa_total, total_h, 0.05),
            "bound_99": rate_bound(fa_total, total_h, 0.01),
            "mtbfa_95_h": mtbfa_bound(fa_total, total_h, 0.05),
            "mtbfa_99_h": mtbfa_bound(fa_total, total_h, 0.01),
            "times": [
                {"id": r["id"], "time": fa["time"], "residuals": fa["residuals"]}
                for r in ok
                for fa in r.get("false_alarms") or []
            ],
        },
        "margins": _margins(healthy, healthy_h),
        "cost": {
            "simulated_hours": sim_h,
            "plant_s": sum(float(r.get("plant_s", 0.0)) for r in ok),
            "diagnosis_s": sum(float(r.get("diagnosis_s", 0.0)) for r in ok),
        },
        "targets": check_targets(spec.targets, detection, _isolation(faulty), fa_total),
    }


def check_targets(
    targets: Mapping[str, Any],
    detection: Mapping[str, Any],
    isolation: Mapping[str, Any],
    false_alarms: int,
) -> list[dict[str, Any]]:
    """Each target of the spec's ``[targets]`` with the measured value and PASS/FAIL
    (``None``: not measurable in this campaign)."""
    out: list[dict[str, Any]] = []

    def add(name: str, goal: Any, value: Any, ok: bool | None) -> None:
        out.append({"target": name, "goal": goal, "value": value, "pass": ok})

    for key, goal in dict(targets.get("detection") or {}).items():
        g = "ramp" if key == "ramp" else _FRACTION_GROUP.get(round(float(key), 4), "other")
        d = detection.get(g)
        if d is None:
            add(f"detection {g}", goal, None, None)
            continue
        share = d["faults_detected"] / d["faults"]
        add(f"faults detected, {g}", f">= {goal:.3f}", f"{d['faults_detected']}/{d['faults']}",
            share >= float(goal) - 1e-9)  # fmt: skip
    if "true_in_set" in targets:
        v = isolation["true_in_set"]
        add("true fault in the reported set", f">= {targets['true_in_set']}", v,
            None if v is None else v >= float(targets["true_in_set"]) - 1e-9)  # fmt: skip
    if "wrong_single" in targets:
        v = isolation["wrong_single"]
        add("wrong single answers", f"<= {targets['wrong_single']}", v,
            v <= int(targets["wrong_single"]))  # fmt: skip
    if "unique_full" in targets:
        full = detection.get("full")
        iso = full["isolation"] if full else None
        per = None
        if full:
            per = iso["unique_correct"] if iso else None
        add("unique and correct at full magnitude", f">= {targets['unique_full']}", per,
            None if per is None else per >= float(targets["unique_full"]) - 1e-9)  # fmt: skip
    if "median_delay_full_s" in targets:
        full = detection.get("full")
        v = full["delay"]["median"] if full else None
        add("median detection delay at full [s]", f"<= {targets['median_delay_full_s']}", v,
            None if v is None else v <= float(targets["median_delay_full_s"]))  # fmt: skip
    if "size_full" in targets:
        goal = dict(targets["size_full"])
        tol = float(goal.get("tolerance", SIZE_TOLERANCE))
        wanted = [str(f) for f in goal.get("faults", [])]
        full = detection.get("full")
        per = (full or {}).get("size") or {}
        ok = [
            f for f in wanted
            if f in per and per[f]["estimated"] > 0 and per[f]["within"] == per[f]["estimated"]
        ]  # fmt: skip
        add(f"size estimate within ±{tol:.0%} at full magnitude", f"{len(wanted)}/{len(wanted)}",
            f"{len(ok)}/{len(wanted)}", len(ok) == len(wanted) if full else None)  # fmt: skip
    if "false_alarms" in targets:
        add("false alarms", f"<= {targets['false_alarms']}", false_alarms,
            false_alarms <= int(targets["false_alarms"]))  # fmt: skip
    return out
