#!/usr/bin/env python3
"""Regenerate the bearing-feature calibration, pywinch/data/bearing_features.toml
(``make feature-calibration``).

Healthy floors: the largest value of each feature over every closed window of the healthy
calibration scenarios (pywinch/scenarios/calibration/, the runs the CUSUM calibration uses).
Ratio bounds: for every bearing fault (defect, unbalance, probe bias of bearings 1 and 2),
runs of the real plant at several sizes, speeds (both directions), payloads and depths; in
the windows after the onset where the hypothesis's own feature is clearly above its healthy
floor, the largest ratio of each other feature to it. The runs are in memory (plant node →
its CAN frames → the diagnosis pipeline with all residual generators): no log files.

Usage: tools/make_feature_calibration.py [--output FILE] [--jobs N]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from pywinch.contract import CmdProfile

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "pywinch" / "scenarios" / "calibration"
OWN_ABOVE_FLOOR = 20.0  # a faulted window counts when its own feature is this far above
# its floor (the healthy noise in the other features is then at most 5 % of it)
ONSET = 2.0
DURATION = 14.0
# the faults' full sizes (issue 12's targets): mode, value
FULL = {
    "f5": ("set", 0.5),  # L_d1 [mm]
    "f14": ("set", 0.5),
    "f6": ("set", 100.0),  # F_u [N]
    "f15": ("set", 200.0),
    "f7": ("offset", 0.2),  # 20 LSB [µm]
    "f13": ("offset", 0.2),
}
SIZES = (1.0, 0.5, 1.0 / 3.0)
# the defect-size relation is also measured at a tenth (its range, 1/10..1 of full)
SIZE_SIZES = (0.1,)
DEFECTS = ("f5", "f14")
# the size relation is fitted on the windows whose ball-pass feature is this far above its
# floor (twice the decision's FLOOR_MARGIN: the healthy noise is then a small part of it)
SIZE_ABOVE_FLOOR = 4.0
OPERATING = (  # (profile, payload [kg], initial depth [m])
    ({"kind": CmdProfile.constant_speed.name, "speed": 0.3}, 15.0, 5.0),
    ({"kind": CmdProfile.constant_speed.name, "speed": 0.7}, 35.0, 4.0),
    ({"kind": CmdProfile.constant_speed.name, "speed": -0.5}, 25.0, 20.0),
    ({"kind": CmdProfile.lower_hoist.name}, 20.0, 5.0),
)


def _windows(
    profile: dict[str, object],
    params: dict[str, float],
    seed: int,
    duration: float,
    faults: Sequence[tuple[str, str, float]],
) -> list[tuple]:
    from pywinch.contract import Message
    from pywinch.dbc import load_dbc
    from pywinch.diagnosis.bulk import assemble_clean
    from pywinch.diagnosis.calibration import library_design
    from pywinch.diagnosis.design import load_calibration
    from pywinch.diagnosis.model import nominal_model
    from pywinch.diagnosis.pipeline import Diagnoser
    from pywinch.hil import build_node, node_frame_arrays
    from pywinch.plant import FaultEvent, Scenario

    # frames that do not change the diagnosis (the payload mass is constant in these runs)
    passive_names = (
        Message.HIL_COMMAND,
        Message.HIL_FAULT_INJECT,
        Message.HIL_PLANT_STATS,
        Message.GW_ALARM,
        Message.GW_STATUS,
        Message.DRIVE_STATUS,
    )
    db = load_dbc(None)
    events = [FaultEvent(f, mode, value, ONSET) for f, mode, value in faults]
    sc = Scenario(
        name="features",
        duration=duration,
        seed=seed,
        noise=True,
        profile=dict(profile),
        params=dict(params),
        faults=events,
    )
    node = build_node(sc)
    fa = node_frame_arrays(node, round(duration / node.tick_s))
    passive = {m.frame_id for m in db.messages if m.name in passive_names}
    block = assemble_clean(db, fa, passive)
    if block is None:
        raise RuntimeError("the plant's frames are not clean")
    model = nominal_model({"m_pl": params.get("m_pl", 20.0)})
    diag = Diagnoser(db, library_design(), load_calibration(), model)
    diag.run_block(block)
    return [
        (w.bearing, w.time, w.one_x, w.mean, w.ball_pass, w.revolutions / w.duration)
        for ws in diag.features.windows.values()
        for w in ws
    ]


def _healthy(path: Path) -> list[tuple]:
    from pywinch.plant import load_scenario

    sc = load_scenario(path)
    return _windows(sc.profile, sc.params, sc.seed, sc.duration, ())


def _faulted(case: tuple[str, float, int]) -> tuple[str, float, list[tuple]]:
    fault, size, k = case
    profile, m_pl, depth = OPERATING[k % len(OPERATING)]
    mode, full = FULL[fault]
    value = full * size
    seed = 3100 + 7 * k + int(fault[1:])
    return (
        fault,
        size,
        _windows(profile, {"m_pl": m_pl, "z_init": depth}, seed, DURATION, [(fault, mode, value)]),
    )


def _size_relation(
    fault: str, faulted: list[tuple[str, float, list[tuple]]], bearing: str, floor: float
) -> list[str]:
    """The defect size from the ball-pass feature: ball_pass = gain · L_d^power ·
    |Ω|^speed_power (L_d in mm, Ω the shaft speed in rev/s), fitted in logs over the
    windows whose feature is clearly above its floor; the relative spread of the size
    one window implies; and the per-size medians (the relation's check over 1/10..1)."""
    full = FULL[fault][1]
    rows = np.array(
        [
            (s * full, w[4], abs(w[5]))
            for f, s, ws in faulted
            if f == fault
            for w in ws
            if w[0] == bearing and w[1] > ONSET + 0.5
        ]
    )
    use = rows[rows[:, 1] > SIZE_ABOVE_FLOOR * floor]
    design = np.column_stack([np.ones(len(use)), np.log(use[:, 0]), np.log(use[:, 2])])
    coef, *_ = np.linalg.lstsq(design, np.log(use[:, 1]), rcond=None)
    gain, power, speed_power = math.exp(coef[0]), float(coef[1]), float(coef[2])
    size = (use[:, 1] / (gain * use[:, 2] ** speed_power)) ** (1.0 / power)
    rel = size / use[:, 0] - 1.0
    rel_sigma = float(np.sqrt(np.mean(rel**2)))
    print(
        f"{bearing} {fault} size: ball_pass = {gain:.4g} L^{power:.3f} |Ω|^{speed_power:.3f} "
        f"on {len(use)} of {len(rows)} windows, size rms error {100 * rel_sigma:.1f} %"
    )
    for s in sorted({float(x) for x in rows[:, 0]}):
        at = rows[rows[:, 0] == s]
        est = (at[:, 1] / (gain * at[:, 2] ** speed_power)) ** (1.0 / power)
        print(
            f"   L_d {s:.3g} mm: {len(at)} windows, median estimate {np.median(est):.3g} mm, "
            f"median ball_pass {np.median(at[:, 1]) / floor:.1f} floors"
        )
    return [
        "# ball_pass [N] = size_gain · L_d [mm] ^ size_power · |Ω [rev/s]| ^ size_speed_power",
        f"size_gain = {gain:.6g}",
        f"size_power = {power:.6g}",
        f"size_speed_power = {speed_power:.6g}",
        f"size_rel_sigma = {rel_sigma:.6g}  # rms relative error of the size from one window",
        f"size_windows = {len(use)}",
    ]


def main(argv: list[str] | None = None) -> int:
    """Simulate, measure the features, write the calibration."""
    from pywinch.diagnosis.features import (
        BEARINGS,
        FEATURES,
        HYPOTHESES,
        OWN_FEATURE,
        SCHEMA,
        SCHEMA_VERSION,
    )

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--output", type=Path, default=ROOT / "pywinch" / "data" / "bearing_features.toml"
    )
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args(argv)
    index = {f: i for i, f in enumerate(FEATURES)}
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        healthy = [w for ws in pool.map(_healthy, sorted(SCENARIOS.glob("*.toml"))) for w in ws]
        cases = [(f, s, k) for f in FULL for s in SIZES for k in range(len(OPERATING))]
        cases += [(f, s, k) for f in DEFECTS for s in SIZE_SIZES for k in range(len(OPERATING))]
        faulted = list(pool.map(_faulted, cases))
    floors: dict[str, dict[str, float]] = {}
    for b in BEARINGS:
        rows = np.array([w[2:5] for w in healthy if w[0] == b.name])
        if len(rows) == 0:
            print(f"no healthy window of {b.name}", file=sys.stderr)
            return 1
        floors[b.name] = {f: float(rows[:, index[f]].max()) for f in FEATURES}
        print(
            f"{b.name}: {len(rows)} healthy windows, floors "
            + ", ".join(f"{f} {v:.3g} N" for f, v in floors[b.name].items())
        )
    lines = [
        "# Bearing-feature calibration: healthy floors and, per hypothesis, the largest ratio",
        "# of each other feature to its own one the plant produced [N/N].",
        "# Generated by tools/make_feature_calibration.py (make feature-calibration); do not edit.",
        f'schema = "{SCHEMA}"',
        f"schema_version = {SCHEMA_VERSION}",
        f"own_above_floor = {OWN_ABOVE_FLOOR}",
        f"healthy_windows = {len(healthy)}",
        "",
    ]
    for b in BEARINGS:
        lines.append(f"[{b.name}.floor]")
        lines += [f"{f} = {floors[b.name][f]:.6g}" for f in FEATURES]
        lines.append("")
        for h in HYPOTHESES:
            fault = b.fault_of(h)
            own = index[OWN_FEATURE[h]]
            floor_own = floors[b.name][OWN_FEATURE[h]]
            rows = np.array(
                [
                    w[2:5]
                    for f, s, ws in faulted
                    if s in SIZES
                    if f == fault
                    for w in ws
                    if w[0] == b.name and w[1] > ONSET + 0.5
                ]
            )
            usable = rows[rows[:, own] > OWN_ABOVE_FLOOR * floor_own] if len(rows) else rows
            if len(usable) == 0:
                print(
                    f"{b.name} {h}: no window with its own feature above the floor", file=sys.stderr
                )
                return 1
            lines.append(f"[{b.name}.{h}]  # {fault}: {len(usable)} windows")
            for k in FEATURES:
                if k == OWN_FEATURE[h]:
                    continue
                ratio = float((usable[:, index[k]] / usable[:, own]).max())
                if not math.isfinite(ratio):
                    return 1
                lines.append(f"high_{k} = {ratio:.6g}")
            print(
                f"{b.name} {h} ({fault}): {len(usable)} of {len(rows)} windows; "
                + lines[-2]
                + ", "
                + lines[-1]
            )
            if h == "defect":
                lines += _size_relation(fault, faulted, b.name, floor_own)
            lines.append("")
    args.output.write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
