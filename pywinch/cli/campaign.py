"""``pywinch campaign``: the product's own fault campaign, from a TOML spec.

Every case (a fault at a magnitude, shape, onset, profile, payload, depth and seed, or a
healthy run) is simulated by the C++ plant and diagnosed in memory, on a local process pool
(--jobs) or a Dask cluster (--scheduler). Results go to DIR/cases.jsonl as they complete
(an interrupted campaign resumes), the report to DIR/report.md, DIR/result.json and PNGs.
The spec format: docs/campaign.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from pywinch.campaign.driver import CampaignRun, list_cases, run_campaign
from pywinch.cli._common import number, print_json_record

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "campaign",
        help="run a fault campaign (TOML spec) and report the diagnostic metrics",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("spec", help="campaign spec (TOML), e.g. campaigns/issue12.toml")
    parser.add_argument(
        "-o", "--output", metavar="DIR", default="campaign-out",
        help="directory for cases.jsonl, result.json, report.md and the figures "
        "(default: %(default)s)",
    )  # fmt: skip
    parser.add_argument(
        "--jobs", type=number("--jobs", at_least=1, integer=True), default=None, metavar="N",
        help="worker processes of the local pool (default: one per core)",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="run on a Dask distributed cluster (e.g. tcp://host:8786) instead",
    )  # fmt: skip
    parser.add_argument("--list", action="store_true", help="print the cases and exit")
    parser.add_argument("--no-plots", action="store_true", help="no PNG figures")
    parser.add_argument(
        "--report-only", action="store_true",
        help="run no case: the report of the cases already in DIR (an interrupted campaign)",
    )  # fmt: skip
    parser.add_argument(
        "--json", action="store_true", help="one JSON object per case, then the metrics"
    )
    parser.set_defaults(func=run)


class _Progress:
    """Cases done of the total, the failed ones and the simulated hours, on one line of
    standard error (a terminal only); with --json nothing is drawn."""

    def __init__(self, json: bool) -> None:
        self.json = json
        self.tty = sys.stderr.isatty()
        self.failed = 0
        self.hours = 0.0
        self.started = time.monotonic()

    def __call__(self, done: int, total: int, record: dict[str, Any]) -> None:
        if record.get("status") != "ok":
            self.failed += 1
            print(f"pywinch campaign: case {record['id']} failed: {record.get('error')}",
                  file=sys.stderr)  # fmt: skip
        else:
            self.hours += float(record.get("duration", 0.0)) / 3600.0
        if self.json:
            print_json_record({"type": "case", **record})
        if not self.tty:
            return
        width = 30
        filled = round(width * done / max(1, total))
        elapsed = time.monotonic() - self.started
        sys.stderr.write(
            f"\r[{'#' * filled:<{width}}] {done}/{total} cases, {self.failed} failed, "
            f"{self.hours:.2f} h simulated, {elapsed:.0f} s  last: {record['id'][:40]:<40}"
        )
        sys.stderr.flush()

    def end(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def _summary(result: CampaignRun) -> None:
    m = result.metrics
    fa = m["false_alarms"]
    print(f"campaign {result.spec.name}: {m['cases']} cases ({result.ran} run now), "
          f"{len(m['failed'])} failed")  # fmt: skip
    for g, d in m["detection"].items():
        iso = d["isolation"]
        print(
            f"  {g:<6} detected {d['detected']}/{d['cases']} (faults {d['faults_detected']}/"
            f"{d['faults']}), delay median {d['delay']['median']}, true in set "
            f"{iso['true_in_set']}, unique correct {iso['unique_correct']}, wrong single "
            f"{iso['wrong_single']}"
        )
    print(
        f"  false alarms {fa['total']} in {fa['hours']:.2f} h; MTBFA >= {fa['mtbfa_95_h']:.2f} h"
        " at 95 %"
    )
    for t in m["targets"]:
        verdict = {True: "PASS", False: "FAIL", None: "n/a"}[t["pass"]]
        print(f"  {verdict:<4} {t['target']}: {t['value']} (goal {t['goal']})")
    print(f"report: {result.files[1]}")


def run(args: argparse.Namespace) -> int:
    """Run the campaign; exit status 0, or 1 when a case failed or a target is missed."""
    if args.list:
        for case in list_cases(args.spec):
            print(case.id)
        return 0
    progress = _Progress(args.json)
    try:
        result = run_campaign(
            args.spec,
            args.output,
            jobs=args.jobs,
            scheduler=args.scheduler,
            progress=progress,
            plots=not args.no_plots,
            report_only=args.report_only,
        )
    finally:
        progress.end()
    if args.json:
        print_json_record({"type": "metrics", **result.metrics})
    else:
        _summary(result)
    missed = any(t["pass"] is False for t in result.metrics["targets"])
    return 1 if result.metrics["failed"] or missed else 0
