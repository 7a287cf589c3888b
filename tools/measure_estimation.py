#!/usr/bin/env python3
"""Measure the live size estimates at full magnitude on cases no table or calibration was
fitted on (the table of docs/diagnosis.md §5.4).

Every fault at its full size (issue 12's targets) as a step, on operating points, payloads,
depths, onsets and seeds outside the sensitivity table's training grid and the bearing
features' calibration: the plant node's frames through the diagnosis session (the live
path, offline), then the final isolation: the leading candidate, and the size estimate
of the true fault (the leader's, or the one the ranking keeps for it when it is in the set
but not leading), its error against the injected size and its reported 2σ.

Usage: tools/measure_estimation.py [--jobs N] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from pywinch.contract import AlarmIsolation, CmdProfile

# fault: (mode, value, truth in the report unit)
FULL: dict[str, tuple[str, float, float]] = {
    "f1": ("set", 15.6, 10.4),  # R_s 5.2 -> 15.6 Ohm: ΔR_s
    "f2": ("scale", 10.0, 0.009),  # b_friction 10x: Δb [N m s/rad]
    "f3": ("offset", 0.05, 50.0),  # i_a bias [mA]
    "f4": ("offset", 20 * 2.3968449810713143e-05, 479.36899621426),  # 20 LSB [µrad]
    "f5": ("set", 0.5, 0.5),  # L_d1 [mm]
    "f6": ("set", 100.0, 100.0),  # F_u [N]
    "f7": ("offset", 0.2, 0.2),  # 20 LSB [µm]
    "f8": ("scale", 0.5, 50.0),  # C_k -50 % [%]
    "f9": ("set", 0.5, 0.5),  # mu_wh [N m s/rad]
    "f10": ("offset", 20 * 5.992112452678286e-06, 119.84224905357),  # [µrad]
    "f11": ("scale", 0.9, 10.0),  # A_w -10 % [%]
    "f12": ("offset", 20e-6, 20.0),  # [µm]
    "f13": ("offset", 0.2, 0.2),  # [µm]
    "f14": ("set", 0.5, 0.5),  # L_d2 [mm]
    "f15": ("set", 200.0, 200.0),  # F_u2 [N]
}
# (name, profile, payload [kg], initial depth [m], onset [s], seed)
POINTS: tuple[tuple[str, dict[str, Any], float, float, float, int], ...] = (
    ("lower_hoist 15 kg", {"kind": CmdProfile.lower_hoist.name}, 15.0, 10.0, 6.0, 5101),
    ("hold 35 kg", {"kind": CmdProfile.hold.name}, 35.0, 14.0, 5.3, 5102),
    ("0.5 m/s down 35 kg", {"kind": CmdProfile.constant_speed.name, "speed": 0.5}, 35.0, 6.0,
     4.7, 5103),
)
DURATION_AFTER = 9.0  # seconds of evidence after the onset


def _case(args: tuple[str, int]) -> dict[str, Any]:
    from pywinch.dbc import default_dbc
    from pywinch.diagnosis.design import load_calibration, load_design
    from pywinch.diagnosis.model import nominal_model
    from pywinch.diagnosis.replay import replay_arrays
    from pywinch.diagnosis.session import DiagnosisSession
    from pywinch.hil import build_node, node_frame_arrays
    from pywinch.plant import FaultEvent, Scenario

    fault, k = args
    point, profile, m_pl, depth, onset, seed = POINTS[k]
    mode, value, truth = FULL[fault]
    sc = Scenario(
        name=f"{fault}-{k}",
        duration=onset + DURATION_AFTER,
        seed=seed + int(fault[1:]),
        profile=dict(profile),
        params={"m_pl": m_pl, "z_init": depth},
        faults=[FaultEvent(fault, mode, value, onset)],
    )
    node = build_node(sc)
    fa = node_frame_arrays(node, round(sc.duration / node.tick_s), True)
    session = DiagnosisSession(
        default_dbc(), load_design(), load_calibration(), nominal_model({"m_pl": m_pl})
    )
    result = replay_arrays(session, fa)
    iso = session.diag.isolator
    cur = iso.current
    sizes = {**iso.estimates, **iso.feature_estimates}
    est = cur.estimate if cur.leading == fault else sizes.get(fault)
    if fault not in cur.candidates:
        est = None
    row: dict[str, Any] = {
        "fault": fault,
        "point": point,
        "detected": result is not None and bool(session.diag.detections),
        "outcome": cur.outcome_name,
        "candidates": list(cur.candidates),
        "leading": cur.leading,
        "truth": truth,
    }
    if est is not None and est.estimated and math.isfinite(est.value):
        row |= {
            "value": est.value,
            "two_sigma": est.two_sigma,
            "unit": est.unit,
            "error_pct": 100.0 * (est.value / truth - 1.0),
            "two_sigma_pct": 100.0 * est.two_sigma / truth,
        }
    return row


def main(argv: list[str] | None = None) -> int:
    """Run the cases, print the table (Markdown), optionally write the rows as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--faults", nargs="*", default=list(FULL))
    args = parser.parse_args(argv)
    cases = [(f, k) for f in args.faults for k in range(len(POINTS))]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(_case, cases))
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1), encoding="utf-8")
    print("| fault | " + " | ".join(p[0] for p in POINTS) + " |")
    print("| --- |" + " --- |" * len(POINTS))
    for f in args.faults:
        cells = []
        for r in (r for r in rows if r["fault"] == f):
            if not r["detected"] or r["outcome"] == AlarmIsolation.no_fault.name:
                cells.append("not detected")
            elif "error_pct" not in r:
                where = "in set" if f in r["candidates"] else "NOT in set"
                cells.append(f"not estimated ({where}, lead {r['leading']})")
            else:
                lead = "" if r["leading"] == f else f" (lead {r['leading']})"
                cells.append(f"{r['error_pct']:+.1f} % ± {r['two_sigma_pct']:.1f} %{lead}")
        print(f"| {f} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
