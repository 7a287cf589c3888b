"""A campaign's report: ``result.json`` (cases + metrics), ``report.md`` and PNG figures.

Figures (matplotlib, no display): ``confusion.png`` (true fault × answer),
``delay.png`` (detection delay per fault at full magnitude and for ramps),
``detection_vs_magnitude.png`` (detection rate per fault against the fraction of its full
magnitude) and, when the campaign has healthy runs, ``margins.png`` (per residual, the
healthy CUSUM maxima as a fraction of the threshold).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pywinch.campaign.metrics import group_of
from pywinch.campaign.spec import CampaignSpec

__all__ = ["FIGURES", "write_report"]

FIGURES = ("confusion.png", "delay.png", "detection_vs_magnitude.png", "margins.png")


def _save(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=90)


def _confusion(metrics: Mapping[str, Any], path: Path) -> bool:
    conf = metrics["confusion"]
    rows = list(conf["rows"])
    if not rows:
        return False
    cols = list(conf["columns"])
    m = np.array([[conf["rows"][r].get(c, 0) for c in cols] for r in rows], dtype=float)
    share = m / np.maximum(1.0, m.sum(axis=1, keepdims=True))
    fig = Figure(figsize=(1.0 + 0.5 * len(cols), 1.2 + 0.4 * len(rows)), layout="constrained")
    ax = fig.add_subplot()
    ax.imshow(share, cmap="Blues", vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(len(cols)), cols, rotation=60, ha="right")
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel("answer (final isolation)")
    ax.set_ylabel("true fault")
    for i in range(len(rows)):
        for j in range(len(cols)):
            if m[i, j]:
                ax.text(j, i, f"{int(m[i, j])}", ha="center", va="center", fontsize=7,
                        color="white" if share[i, j] > 0.6 else "black")  # fmt: skip
    ax.set_title("confusion matrix (cases; shade: share of the row)")
    _save(fig, path)
    return True


def _delay(records: Sequence[Mapping[str, Any]], faults: Sequence[str], path: Path) -> bool:
    groups = {"full": "step, full magnitude", "ramp": "ramp to full over its ramp time"}
    data = {
        g: [
            [
                float(r["delay"])
                for r in records
                if r.get("fault") == f and r.get("detected") and group_of(r) == g
            ]
            for f in faults
        ]
        for g in groups
    }
    if not any(v for g in data.values() for v in g):
        return False
    fig = Figure(figsize=(8.0, 4.5), layout="constrained")
    axes = fig.subplots(1, 2, sharey=False)
    for ax, (g, label) in zip(axes, groups.items(), strict=True):
        for k, values in enumerate(data[g]):
            if values:
                ax.plot([k] * len(values), values, "o", ms=3, alpha=0.6, color="C0")
                ax.plot([k - 0.3, k + 0.3], [np.median(values)] * 2, color="C3")
        ax.set_xticks(range(len(faults)), faults, rotation=60)
        ax.set_yscale("log")
        ax.set_ylabel("detection delay [s]")
        ax.set_title(label, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("detection delay per fault (red: median)")
    _save(fig, path)
    return True


def _vs_magnitude(metrics: Mapping[str, Any], path: Path) -> bool:
    det = metrics["detection"]
    groups = [g for g in ("tenth", "third", "full", "ramp") if g in det]
    faults = list(metrics["faults"])
    if not groups or not faults:
        return False
    rate = np.full((len(faults), len(groups)), np.nan)
    for i, f in enumerate(faults):
        for j, g in enumerate(groups):
            v = det[g]["per_fault"].get(f)
            if v:
                rate[i, j] = v["rate"]
    fig = Figure(figsize=(4.8, 1.2 + 0.32 * len(faults)), layout="constrained")
    ax = fig.add_subplot()
    cmap = colormaps["RdYlGn"].with_extremes(bad="lightgray")  # gray: no case there
    ax.imshow(np.ma.masked_invalid(rate), cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto")
    labels = {"tenth": "1/10 step", "third": "1/3 step", "full": "full step", "ramp": "ramp"}
    ax.set_xticks(range(len(groups)), [labels[g] for g in groups])
    ax.set_yticks(range(len(faults)), faults)
    for i in range(len(faults)):
        for j in range(len(groups)):
            v = det[groups[j]]["per_fault"].get(faults[i])
            text = f"{v['detected']}/{v['cases']}" if v else "-"
            ax.text(j, i, text, ha="center", va="center", fontsize=7)
    ax.set_xlabel("magnitude (fraction of the full size) and shape")
    ax.set_title("detection rate against fault magnitude", fontsize=10)
    _save(fig, path)
    return True


def _margins(records: Sequence[Mapping[str, Any]], path: Path) -> bool:
    healthy = [r for r in records if r.get("healthy") and r.get("status") == "ok"]
    names = sorted(
        {n for r in healthy for n in (r.get("residuals") or {})},
        key=lambda s: int(s[1:]) if s[1:].isdigit() else 0,
    )
    values = [
        [
            float(r["residuals"][n]["max_cusum_ratio"])
            for r in healthy
            if n in r["residuals"] and r["residuals"][n]["max_cusum_ratio"] is not None
        ]
        for n in names
    ]
    if not any(values):
        return False
    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    ax.boxplot([v or [math.nan] for v in values], whis=(0, 100))
    ax.set_xticks(range(1, len(names) + 1), names)
    ax.axhline(1.0, color="C3", lw=1, label="threshold h")
    ax.set_ylabel("largest CUSUM per healthy run / h")
    ax.set_title(f"healthy margin ({len(healthy)} runs; whiskers: min-max)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    _save(fig, path)
    return True


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if math.isinf(v):
            return "∞"
        return f"{v:.{digits}g}"
    return str(v)


def _pct(v: Any) -> str:
    return "-" if v is None else f"{100.0 * float(v):.1f} %"


def _markdown(
    spec: CampaignSpec,
    metrics: Mapping[str, Any],
    header: Mapping[str, Any],
    figures: Sequence[str],
) -> str:
    m = metrics
    fa = m["false_alarms"]
    commit = header.get("commit") or "unknown"
    dirty = " (with uncommitted changes)" if header.get("dirty") else ""
    lines = [
        f"# Campaign `{spec.name}`",
        "",
        f"Spec `{header.get('spec')}` (sha256 {header.get('spec_hash')}); made with commit "
        f"`{commit}`{dirty}, {header.get('version') and 'pywinch ' + str(header['version'])}, "
        f"_core build `{header.get('build_id')}`."
        + "".join(
            f" Resumed at commit `{r.get('commit')}`{' (dirty)' if r.get('dirty') else ''}."
            for r in header.get("resumed", [])
        ),
        "",
        f"{m['cases']} cases: {m['fault_cases']} with a fault, {m['healthy_cases']} healthy, "
        f"{len(m['failed'])} failed; {m['cost']['simulated_hours']:.2f} h simulated "
        f"(plant {m['cost']['plant_s']:.0f} s, diagnosis {m['cost']['diagnosis_s']:.0f} s of "
        "CPU).",
        "",
    ]
    total = int(header.get("spec_cases") or m["cases"])
    if m["cases"] < total:
        lines += [
            f"**Partial: {m['cases']} of the spec's {total} cases** (the campaign was "
            "interrupted; "
            + (
                "cases run in a shuffled order, so these are a uniform sample of the grid"
                if header.get("order") == "shuffled"
                else "cases ran in the spec's order, so these are the first of its grid"
            )
            + "; the same command resumes it).",
            "",
        ]
    if m["targets"]:
        lines += ["## Targets", "", "| target | goal | measured | |", "|---|---|---|---|"]
        for t in m["targets"]:
            verdict = {True: "PASS", False: "FAIL", None: "n/a"}[t["pass"]]
            lines.append(f"| {t['target']} | {t['goal']} | {_fmt(t['value'])} | {verdict} |")
        lines.append("")
    if m["detection"]:
        lines += [
            "## Detection and isolation",
            "",
            "| group | cases | detection rate | faults detected | missed | delay median [s] "
            "| delay p90 [s] | true in set | unique correct | wrong single | mean set size |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for g, d in m["detection"].items():
            iso = d["isolation"]
            lines.append(
                f"| {g} | {d['cases']} | {d['rate']:.3f} | {d['faults_detected']}/{d['faults']}"
                f" | {', '.join(d['faults_missed']) or '-'} | {_fmt(d['delay']['median'])} | "
                f"{_fmt(d['delay']['p90'])} | {_fmt(iso['true_in_set'])} | "
                f"{_fmt(iso['unique_correct'])} | {iso['wrong_single']} | "
                f"{_fmt(iso['mean_set_size'])} |"
            )
        iso = m["isolation"]
        lines += [
            "",
            f"All detected fault cases: true fault in the reported set "
            f"{_fmt(iso['true_in_set'])}, unique and correct {_fmt(iso['unique_correct'])}, "
            f"**{iso['wrong_single']} wrong single answers**, mean set size "
            f"{_fmt(iso['mean_set_size'])} (largest {_fmt(iso['max_set_size'])}); mean "
            f"confidence of the answer {_fmt(iso['mean_confidence'])}; size estimates "
            f"reported in {m['estimates_reported']} cases. Detection accuracy (cases "
            f"correctly classified faulty/healthy, no alarm before an onset): "
            f"{_fmt(m['detection_accuracy'])}.",
            "",
        ]
        groups = list(m["detection"])
        lines += [
            "Detected / cases per fault and group, and per profile (all fault cases):",
            "",
            "| fault | " + " | ".join(groups) + " | " + " | ".join(m["per_profile"]["profiles"])
            + " |",
            "|---" * (1 + len(groups) + len(m["per_profile"]["profiles"])) + "|",
        ]  # fmt: skip
        for f in m["faults"]:
            cells = []
            for g in groups:
                v = m["detection"][g]["per_fault"].get(f)
                cells.append(f"{v['detected']}/{v['cases']}" if v else "-")
            for p in m["per_profile"]["profiles"]:
                v = m["per_profile"]["rows"][f][p]
                cells.append(f"{v['detected']}/{v['cases']}" if v["cases"] else "-")
            lines.append(f"| {f} | " + " | ".join(cells) + " |")
        lines.append("")
        nv = m.get("not_visible") or {}
        if nv.get("cases"):
            lines += [
                f"Not scored: {nv['cases']} fault cases in a condition where the design sees "
                f"their fault with no residual ({nv['detected']} of them alarmed anyway): "
                + ", ".join(
                    f"{f} {v['detected']}/{v['cases']} ({', '.join(v['conditions'])})"
                    for f, v in nv["per_fault"].items()
                )
                + ".",
                "",
            ]
        full = m["detection"].get("full")
        if full:
            lines += ["Per fault at full magnitude (steps); the size columns count the detected "
                      "cases whose final leading candidate is the true fault with an estimate, "
                      "|error| relative to the injected size:", "",
                      "| fault | detected | delay median [s] | delay max [s] | estimated | "
                      "median abs error | max abs error | within tolerance | truth in ±2σ |",
                      "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
            for f, v in full["per_fault"].items():
                dl = full["delay_per_fault"][f]
                sz = full.get("size", {}).get(f) or {}
                lines.append(
                    f"| {f} | {v['detected']}/{v['cases']} | {_fmt(dl['median'])} | "
                    f"{_fmt(dl['max'])} | {sz.get('estimated', 0)}/{sz.get('detected', 0)} | "
                    f"{_pct(sz.get('median_abs_error'))} | {_pct(sz.get('max_abs_error'))} | "
                    f"{sz.get('within', 0)} | {sz.get('covered_2sigma', 0)} |"
                )
            lines.append("")
    lines += [
        "## False alarms",
        "",
        f"{fa['total']} false alarms in {fa['hours']:.2f} h of healthy operation "
        f"({fa['healthy_hours']:.2f} h of healthy runs: {fa['in_healthy']}; "
        f"{fa['pre_onset_hours']:.2f} h before the onsets of fault cases: "
        f"{fa['before_onset']}).",
        f"Upper bound on the false-alarm rate: {_fmt(fa['bound_95'])} /h at 95 %, "
        f"{_fmt(fa['bound_99'])} /h at 99 % (one-sided, Poisson); MTBFA ≥ "
        f"{_fmt(fa['mtbfa_95_h'])} h at 95 %, ≥ {_fmt(fa['mtbfa_99_h'])} h at 99 %.",
        "",
    ]
    for t in fa["times"][:20]:
        lines.append(f"- `{t['id']}` at {t['time']:.3f} s: {', '.join(t['residuals'])}")
    if fa["times"]:
        lines.append("")
    if m["margins"]:
        lines += [
            "Healthy margin per residual (largest CUSUM of a healthy run / threshold; "
            "upcrossings per healthy hour of h/4, h/2, 3h/4):",
            "",
            "| residual | max | p99 | median | h/4 /h | h/2 /h | 3h/4 /h |",
            "|---|---|---|---|---|---|---|",
        ]
        for r, v in m["margins"].items():
            c = v["crossings_per_hour"]
            lines.append(
                f"| {r} | {_fmt(v['max'])} | {_fmt(v['p99'])} | {_fmt(v['median'])} | "
                f"{_fmt(c.get('0.25'))} | {_fmt(c.get('0.5'))} | {_fmt(c.get('0.75'))} |"
            )
        lines.append("")
    if m["failed"]:
        lines += ["## Failed cases", ""]
        lines += [f"- `{f['id']}`: {f['error']}" for f in m["failed"][:50]]
        lines.append("")
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{Path(f).stem}]({f})" for f in figures]
        lines.append("")
    return "\n".join(lines)


def write_report(
    out: Path,
    spec: CampaignSpec,
    records: Sequence[Mapping[str, Any]],
    metrics: Mapping[str, Any],
    header: Mapping[str, Any],
    *,
    plots: bool = True,
) -> list[Path]:
    """Write ``result.json``, the figures and ``report.md`` into ``out``; the files."""
    files: list[Path] = []
    figures: list[str] = []
    if plots:
        ok = [r for r in records if r.get("status") == "ok"]
        makers: dict[str, Callable[[Path], bool]] = {
            "confusion.png": lambda p: _confusion(metrics, p),
            "delay.png": lambda p: _delay(ok, metrics["faults"], p),
            "detection_vs_magnitude.png": lambda p: _vs_magnitude(metrics, p),
            "margins.png": lambda p: _margins(ok, p),
        }
        for name, make in makers.items():
            if make(out / name):
                figures.append(name)
                files.append(out / name)
    result = out / "result.json"
    result.write_text(
        json.dumps({"campaign": dict(header), "metrics": metrics, "cases": list(records)},
                   indent=1, sort_keys=True, default=str) + "\n",
        encoding="utf-8",
    )  # fmt: skip
    report = out / "report.md"
    report.write_text(_markdown(spec, metrics, header, figures), encoding="utf-8")
    return [result, report, *files]
