"""The executor layer of ``pywinch campaign`` (and later of ``pywinch replay LOG... --jobs``):
scaling from 1 to 2 local workers, and the per-job overhead of the local pool and of the Dask
path.

Measures, in one run:

1. a batch of real campaign cases (``--cases`` hold/lower_hoist cases of ``--seconds``
   simulated seconds, the C++ plant + the in-memory diagnosis of
   :func:`pywinch.campaign.run.run_case`) on ``LocalExecutor(1)``, ``LocalExecutor(2)`` and a
   ``distributed.LocalCluster(n_workers=2, processes=True)``: wall time, cases/s, speed-up;
2. the per-job overhead: ``--trivial`` jobs that do nothing (``_noop``) through the local
   pool and the Dask cluster, wall time per job (submission, pickling, scheduling, result).

The workers start before the timing (one warm-up job each), so start-up is reported apart.
The machine is shared: the load average is printed with the figures.

    .venv/bin/python benchmarks/campaign_executor.py            # about 2-4 min
    .venv/bin/python benchmarks/campaign_executor.py --cases 4 --seconds 10
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

from pywinch.campaign.run import run_case
from pywinch.campaign.spec import Case
from pywinch.contract import CmdProfile
from pywinch.executor import DaskExecutor, Executor, LocalExecutor


def _noop(x: int) -> int:
    return x


def _cases(n: int, seconds: float) -> list[Case]:
    kinds = (CmdProfile.hold.name, CmdProfile.lower_hoist.name)
    profiles: list[tuple[str, dict[str, float | str]]] = [(k, {"kind": k}) for k in kinds]
    return [
        Case(
            id=f"bench-{k}",
            seed=1000 + k,
            duration=seconds,
            profile_name=profiles[k % 2][0],
            profile=profiles[k % 2][1],
            payload_kg=20.0,
            depth_m=12.0,
        )
        for k in range(n)
    ]


def _timed(ex: Executor, fn: Any, items: list[Any]) -> float:
    list(ex.map_unordered(_noop, list(range(ex.workers))))  # every worker up
    started = time.perf_counter()
    outcomes = list(ex.map_unordered(fn, items))
    wall = time.perf_counter() - started
    bad = [o.error for o in outcomes if not o.ok]
    if bad:
        raise SystemExit(f"a job failed: {bad[0]}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--trivial", type=int, default=400)
    args = ap.parse_args()
    import distributed

    local_cluster: Any = distributed.LocalCluster

    cases = _cases(args.cases, args.seconds)
    sim = args.cases * args.seconds
    print(f"load average at start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    print(f"{args.cases} cases x {args.seconds:g} s simulated (plant + diagnosis in memory)\n")
    rows: list[tuple[str, float, float]] = []
    started = time.perf_counter()
    with LocalExecutor(1) as one:
        rows.append(("local, 1 worker", _timed(one, run_case, cases), 0.0))
        rows[-1] = (rows[-1][0], rows[-1][1], _timed(one, _noop, list(range(args.trivial))))
    with LocalExecutor(2) as two:
        rows.append(("local, 2 workers", _timed(two, run_case, cases), 0.0))
        rows[-1] = (rows[-1][0], rows[-1][1], _timed(two, _noop, list(range(args.trivial))))
    t0 = time.perf_counter()
    with (
        local_cluster(
            n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        DaskExecutor(cluster.scheduler_address) as dask,
    ):
        up = time.perf_counter() - t0
        rows.append(("Dask LocalCluster, 2 workers", _timed(dask, run_case, cases), 0.0))
        rows[-1] = (rows[-1][0], rows[-1][1], _timed(dask, _noop, list(range(args.trivial))))
    base = rows[0][1]
    print("| executor | wall [s] | cases/s | speed-up vs 1 worker | x real time "
          f"| overhead per trivial job [ms] ({args.trivial} jobs) |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for name, wall, trivial in rows:
        print(
            f"| {name} | {wall:.1f} | {args.cases / wall:.2f} | {base / wall:.2f} | "
            f"{sim / wall:.0f} | {1000 * trivial / args.trivial:.2f} |"
        )
    print(f"\nDask cluster start-up (2 worker processes + build check): {up:.1f} s")
    print(f"total {time.perf_counter() - started:.0f} s; load average at end "
          f"{os.getloadavg()[0]:.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
