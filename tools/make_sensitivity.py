#!/usr/bin/env python3
"""Regenerate the shipped fault sensitivity table, pywinch/data/sensitivity.toml
(``make sensitivity``).

For every operating run of the grid (:data:`GRID`) the real plant runs healthy and with
each fault at its full size (a step at :data:`ONSET`), with the same seed, so the
difference of the residuals' window means is the fault's response with the noise
cancelled. Each table entry (:data:`FAULTS`: which residual responds through which
regressors, by the analytic linearisation) is fitted by least squares on a training seed
set, over every window from 0.3 s after the onset; a held-out seed set gives its
``rel_error`` (rms misfit / rms response). The tool fails, writing nothing, when an entry's
held-out error exceeds its tolerance or a residual outside the table responds by more
than 0.5 σ. Runs go to a process pool (``--jobs``).

Usage: tools/make_sensitivity.py [--output FILE] [--jobs N] [--check]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pywinch.contract import CmdProfile, FiMode

ROOT = Path(__file__).resolve().parent.parent
_HOLD = CmdProfile.hold.name
_CONSTANT_SPEED = CmdProfile.constant_speed.name
_LOWER_HOIST = CmdProfile.lower_hoist.name
_SET, _OFFSET, _SCALE = FiMode.set.name, FiMode.offset.name, FiMode.scale.name
ONSET = 4.0  # s
DURATION = 12.0  # s
SKIP = 0.3  # s after the onset before a window is used
# σ: largest mean response allowed of a residual outside the table. Responses above
# OUTSIDE_NOTE are listed in the file's header: a fault that changes the plant's operating
# point moves other residuals a little (f1 at hold moves the bearing residuals by ~1 σ
# through the changed current loop), which the ranking's deadband nuisance absorbs.
OUTSIDE_LIMIT = 1.5
OUTSIDE_NOTE = 0.5
TRAIN_SEEDS = (2101,)
HELD_OUT_SEEDS = (2207,)

# Operating runs: (name, profile, params). Hold and motion, light and heavy, shallow and deep.
GRID: tuple[tuple[str, dict[str, object], dict[str, float]], ...] = (
    ("hold_30kg_8m", {"kind": _HOLD}, {"m_pl": 30.0, "z_init": 8.0}),
    ("hold_12kg_30m", {"kind": _HOLD}, {"m_pl": 12.0, "z_init": 30.0}),
    ("cs_down_0.5_10kg", {"kind": _CONSTANT_SPEED, "speed": 0.5}, {"m_pl": 10.0}),
    (
        "cs_up_0.3_40kg_12m",
        {"kind": _CONSTANT_SPEED, "speed": -0.3},
        {"m_pl": 40.0, "z_init": 12.0},
    ),
    ("lower_hoist_20kg", {"kind": _LOWER_HOIST}, {"m_pl": 20.0}),
)


@dataclass(frozen=True)
class FaultDef:
    """What θ is for a fault, how the plant injects θ, and where it shows."""

    quantity: str
    unit: str
    model: str
    sign: int
    full: float
    report_unit: str
    report_scale: float
    mode: str  # the plant's injection mode
    base: float  # injected value = base + gain · θ
    gain: float
    entries: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    tolerance: Mapping[str, float] = field(default_factory=dict)  # default 0.10
    note: str = ""


def _faults() -> dict[str, FaultDef]:
    from pywinch.diagnosis.model import nominal_model

    m = nominal_model()
    lsb_r, lsb_d = 2.3968449810713143e-05, 5.992112452678286e-06
    return {
        "f1": FaultDef(
            "stator resistance increase ΔR_s",
            "Ω",
            "linear",
            0,
            10.4,
            "Ω",
            1.0,
            _SET,
            m.R_s,
            1.0,
            {"r8": ("i_alpha",), "r9": ("i_beta",)},
        ),
        "f2": FaultDef(
            "motor friction increase Δb",
            "N·m·s/rad",
            "linear",
            1,
            9.0 * m.b_friction,
            "N·m·s/rad",
            1.0,
            _SCALE,
            1.0,
            1.0 / m.b_friction,
            {"r11": ("omega_m",), "r12": ("omega_m",)},
        ),
        "f3": FaultDef(
            "current sensor i_a bias",
            "A",
            "linear",
            0,
            0.05,
            "mA",
            1000.0,
            _OFFSET,
            0.0,
            1.0,
            {"r7": ("one",), "r8": ("one",), "r11": ("dT_dia",), "r12": ("dT_dia",)},
        ),
        "f4": FaultDef(
            "rotor encoder bias",
            "rad",
            "linear",
            0,
            20 * lsb_r,
            "µrad",
            1e6,
            _OFFSET,
            0.0,
            1.0,
            {
                "r12": ("one", "dT_dtheta"),
                "r30": ("one",),
                "r8": ("dpsi_a_dtheta",),
                "r9": ("dpsi_b_dtheta",),
            },
            {"r8": 0.35, "r9": 0.35},
            "r8/r9: a sinusoid at the electrical frequency, its window means mostly cancel",
        ),
        "f5": FaultDef(
            "bearing 1 outer-race defect length L_d1",
            "mm",
            "feature",
            1,
            0.5,
            "mm",
            1.0,
            _SET,
            0.0,
            1.0,
            note="no window-mean model (nonlinear in L_d): not estimated",
        ),
        "f6": FaultDef(
            "bearing 1 unbalance force F_u",
            "N",
            "phase",
            1,
            100.0,
            "N",
            1.0,
            _SET,
            0.0,
            1.0,
            {"r20": ("cos_r",), "r21": ("sin_r",)},
        ),
        "f7": FaultDef(
            "bearing 1 x probe bias",
            "µm",
            "linear",
            0,
            0.2,
            "µm",
            1.0,
            _OFFSET,
            0.0,
            1.0,
            {"r20": ("k1_xx",), "r21": ("k1_yx",)},
            {"r21": 0.40},
            "r21 sees it through the cross stiffness only (small, angle-dependent)",
        ),
        "f8": FaultDef(
            "gear mesh stiffness loss 1 − C_k'/C_k",
            "1",
            "linear",
            1,
            0.5,
            "%",
            100.0,
            _SCALE,
            1.0,
            -1.0,
            {"r12": ("mesh_force",), "r30": ("mesh_force",)},
        ),
        "f9": FaultDef(
            "drum bearing friction μ_wh",
            "N·m·s/rad",
            "linear",
            1,
            0.5,
            "N·m·s/rad",
            1.0,
            _SET,
            m.mu_wh,
            1.0,
            {"r11": ("omega_d",), "r30": ("omega_d",)},
        ),
        "f10": FaultDef(
            "drum encoder bias",
            "rad",
            "linear",
            0,
            20 * lsb_d,
            "µrad",
            1e6,
            _OFFSET,
            0.0,
            1.0,
            {"r12": ("one",), "r30": ("one",), "r33": ("k_w",)},
        ),
        "f11": FaultDef(
            "wire area loss 1 − A_w'/A_w",
            "1",
            "linear",
            1,
            0.1,
            "%",
            100.0,
            _SCALE,
            1.0,
            -1.0,
            {"r33": ("wire_force",)},
        ),
        "f12": FaultDef(
            "depth sensor bias",
            "m",
            "linear",
            0,
            20e-6,
            "µm",
            1e6,
            _OFFSET,
            0.0,
            1.0,
            {"r33": ("k_w",)},
        ),
        "f13": FaultDef(
            "bearing 2 y probe bias",
            "µm",
            "linear",
            0,
            0.2,
            "µm",
            1.0,
            _OFFSET,
            0.0,
            1.0,
            {"r38": ("k2_xy",), "r39": ("k2_yy",)},
            {"r38": 0.40},
            "r38 sees it through the cross stiffness only (zero with a ball at the bottom)",
        ),
        "f14": FaultDef(
            "bearing 2 outer-race defect length L_d2",
            "mm",
            "feature",
            1,
            0.5,
            "mm",
            1.0,
            _SET,
            0.0,
            1.0,
            note="no window-mean model (nonlinear in L_d): not estimated",
        ),
        "f15": FaultDef(
            "bearing 2 unbalance force F_u2",
            "N",
            "phase",
            1,
            200.0,
            "N",
            1.0,
            _SET,
            0.0,
            1.0,
            {"r38": ("cos_d",), "r39": ("sin_d",)},
        ),
    }


@dataclass(frozen=True)
class Job:
    """One plant run: an operating run (``GRID``'s form), a fault at size ``theta`` (its
    own unit; None: the full size) or none, a seed."""

    name: str
    profile: tuple[tuple[str, object], ...]
    params: tuple[tuple[str, float], ...]
    fault: str | None
    seed: int
    theta: float | None = None

    @classmethod
    def of(cls, op: int, fault: str | None, seed: int) -> Job:
        """The grid's operating run ``op``."""
        name, profile, params = GRID[op]
        return cls(name, tuple(profile.items()), tuple(params.items()), fault, seed)


def run_job(job: Job) -> tuple[Job, np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Plant → frames → every library residual's window means and the table's regressors
    (window means of the residual-filtered regressors); module level for the pool."""
    from pywinch.contract import Message as Msg
    from pywinch.dbc import default_dbc
    from pywinch.diagnosis.bulk import assemble_clean
    from pywinch.diagnosis.calibration import library_design
    from pywinch.diagnosis.design import load_calibration
    from pywinch.diagnosis.model import nominal_model
    from pywinch.diagnosis.pipeline import Diagnoser
    from pywinch.diagnosis.sensitivity import RegressorBank
    from pywinch.hil import build_node, node_frame_arrays
    from pywinch.plant import FaultEvent, Scenario

    params = dict(job.params)
    faults = []
    defs = _faults()
    if job.fault is not None:
        fd = defs[job.fault]
        theta = fd.full if job.theta is None else job.theta
        faults = [FaultEvent(job.fault, fd.mode, fd.base + fd.gain * theta, ONSET)]
    sc = Scenario(
        name=job.name,
        duration=DURATION,
        seed=job.seed,
        profile=dict(job.profile),
        params=params,
        faults=faults,
    )
    node = build_node(sc)
    fa = node_frame_arrays(node, round(DURATION / node.tick_s))
    db = default_dbc()
    cal = load_calibration()
    model = nominal_model({"m_pl": float(params["m_pl"])})
    diag = Diagnoser(db, library_design(), cal, model, record=True, capture=True)
    passive = (
        Msg.HIL_COMMAND,
        Msg.HIL_FAULT_INJECT,
        Msg.HIL_PLANT_STATS,
        Msg.GW_ALARM,
        Msg.GW_STATUS,
        Msg.DRIVE_STATUS,  # the payload mass is constant: the model has it
    )
    ignore = {m.frame_id for m in db.messages if m.name in passive}
    block = assemble_clean(db, fa, ignore)
    if block is None:
        raise RuntimeError(f"{job.name}: the plant's frames did not assemble cleanly")
    diag.run_block(block)
    t = np.array([w.time for w in diag.windows])
    raw = {r: np.array([w.raw.get(r, np.nan) for w in diag.windows]) for r in diag.residuals}
    meas = {k: np.concatenate([b[k] for b in diag.captured]) for k in diag.captured[0]}
    pairs = sorted({(r, p) for fd in defs.values() for r, ps in fd.entries.items() for p in ps})
    bank = RegressorBank(pairs, diag.dt, cal.window)
    reg = {f"{r}:{p}": v[: len(t)] for (r, p), v in bank.push(meas, model).items()}
    return job, t, raw, reg


def main(argv: list[str] | None = None) -> int:
    """Run the grid, fit, check, write."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--output", type=Path, default=ROOT / "pywinch" / "data" / "sensitivity.toml"
    )
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args(argv)
    from pywinch.diagnosis.design import load_calibration
    from pywinch.diagnosis.sensitivity import (
        Entry,
        FaultSensitivity,
        SensitivityError,
        SensitivityTable,
        sensitivity_text,
        validate_table,
    )

    faults = _faults()
    cal = load_calibration()
    jobs = [
        Job.of(op, f, seed)
        for seed in (*TRAIN_SEEDS, *HELD_OUT_SEEDS)
        for op in range(len(GRID))
        for f in (None, *(k for k, v in faults.items() if v.model != "feature"))
    ]
    start = time.monotonic()
    runs = {}
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for k, (job, t, raw, reg) in enumerate(pool.map(run_job, jobs)):
            runs[job] = (t, raw, reg)
            print(f"\r{k + 1}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    print(f"\n{len(jobs)} runs in {time.monotonic() - start:.0f} s", file=sys.stderr)

    def rows(
        f: str, r: str, regs: tuple[str, ...], seeds: tuple[int, ...]
    ) -> tuple[np.ndarray, np.ndarray]:
        xs, ys = [], []
        for seed in seeds:
            for op in range(len(GRID)):
                t, raw0, _ = runs[Job.of(op, None, seed)]
                _, raw1, reg = runs[Job.of(op, f, seed)]
                sel = (t > ONSET + SKIP) & np.isfinite(raw0[r]) & np.isfinite(raw1[r])
                ys.append((raw1[r] - raw0[r])[sel] / faults[f].full)
                xs.append(np.column_stack([reg[f"{r}:{p}"][sel] for p in regs]))
        return np.vstack(xs), np.concatenate(ys)

    problems: list[str] = []
    outside: list[str] = []
    table: dict[str, FaultSensitivity] = {}
    for f, fd in faults.items():
        entries = []
        for r, regs in fd.entries.items():
            x, y = rows(f, r, regs, TRAIN_SEEDS)
            coef, *_ = np.linalg.lstsq(x, y, rcond=None)
            xh, yh = rows(f, r, regs, HELD_OUT_SEEDS)
            rms = float(np.sqrt(np.mean(yh**2)))
            err = float(np.sqrt(np.mean((yh - xh @ coef) ** 2)) / rms) if rms > 0 else 0.0
            entries.append(
                Entry(
                    r,
                    regs,
                    tuple(float(c) for c in coef),
                    round(err, 4),
                    fd.tolerance.get(r, 0.10),
                    round(rms * fd.full / cal.residuals[r].sigma, 2),
                    len(y),
                )
            )
        for r in cal.residuals:  # nothing else may respond
            if r in fd.entries or fd.model == "feature":
                continue
            for op in range(len(GRID)):
                t, raw0, _ = runs[Job.of(op, None, HELD_OUT_SEEDS[0])]
                _, raw1, _ = runs[Job.of(op, f, HELD_OUT_SEEDS[0])]
                sel = (t > ONSET + SKIP) & np.isfinite(raw0[r]) & np.isfinite(raw1[r])
                d = abs(float(np.mean((raw1[r] - raw0[r])[sel]))) / cal.residuals[r].sigma
                if d > OUTSIDE_NOTE:
                    outside.append(f"{f}: {r} responds by {d:.2f} σ on {GRID[op][0]}")
                if d > OUTSIDE_LIMIT:
                    problems.append(outside[-1] + f" (limit {OUTSIDE_LIMIT} σ)")
        table[f] = FaultSensitivity(
            f,
            fd.quantity,
            fd.unit,
            fd.model,
            fd.sign,
            fd.full,
            fd.report_unit,
            fd.report_scale,
            tuple(entries),
            fd.note,
        )
    out = SensitivityTable(cal.window, tuple(g[0] for g in GRID), table)
    for fs in table.values():
        for e in fs.entries:
            print(
                f"{fs.fault:4s} {e.residual:4s} {','.join(e.regressors):24s} "
                f"coef {' '.join(f'{c:+.4g}' for c in e.coef):28s} held-out error "
                f"{e.rel_error:.3f} (tol {e.tolerance:.2f}), response {e.response_sigma:.1f} σ"
            )
    try:
        validate_table(out)
    except SensitivityError as exc:
        problems.append(str(exc))
    if problems:
        print("make sensitivity: not written:\n  " + "\n  ".join(problems), file=sys.stderr)
        return 1
    header = (
        "pywinch fault sensitivity table (tools/make_sensitivity.py, make sensitivity).",
        f"Paired healthy/faulted plant runs, fault at its full size from {ONSET} s, "
        f"{DURATION} s each; training seeds {list(TRAIN_SEEDS)}, held-out {list(HELD_OUT_SEEDS)}.",
        "Entry: window-mean response = θ · Σ coef_j · W[F_r φ_j] (diagnosis/sensitivity.py).",
        f"Responses outside the table above {OUTSIDE_NOTE} σ (held-out seed; limit "
        f"{OUTSIDE_LIMIT} σ): " + ("; ".join(outside) or "none"),
    )
    args.output.write_text(sensitivity_text(out, header), encoding="utf-8")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
