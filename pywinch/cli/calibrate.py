"""``pywinch calibrate``: CUSUM parameters from healthy recordings.

Runs every log (candump/ASC/BLF of a healthy winch, simulated or recorded) through the
diagnosis's residual generators, estimates each residual's healthy mean and long-run spread
(batch means, so correlated windows widen it), its quantisation deadband, and sets the
CUSUM threshold for the target mean time between false alarms of the whole service.
Prints, per residual, the minimum detectable change and the check of the healthy data
against the new thresholds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pywinch.cli._common import CliError, add_dbc_argument, number, print_json_record
from pywinch.diagnosis.calibration import calibrate_logs, write_calibration

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "calibrate",
        help="CUSUM thresholds from healthy logs for a target mean time between false alarms",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("logs", nargs="+", help="healthy candump/ASC/BLF logs")
    parser.add_argument("-o", "--output", required=True, help="calibration file to write (TOML)")
    add_dbc_argument(parser)
    parser.add_argument(
        "--config",
        metavar="FILE",
        default=None,
        help="diagnosis config (TOML) with [model] overrides",
    )
    parser.add_argument(
        "--mtbfa-hours",
        type=number("--mtbfa-hours", above=0),
        default=8.0,
        help="target mean time between false alarms, hours (default 8)",
    )
    parser.add_argument(
        "--delta",
        type=number("--delta", above=0),
        default=1.0,
        help="change to detect, in healthy standard deviations (default 1)",
    )
    parser.add_argument(
        "--window",
        type=number("--window", at_least=5, integer=True),
        default=50,
        help="decision window, samples (default 50 = 50 ms)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")
    parser.add_argument("--json", action="store_true", help="one JSON object per residual")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Calibrate and write the file."""
    out = Path(args.output)
    if out.exists() and not args.force:
        raise CliError(f"{out} exists (use --force to overwrite)")
    if not args.mtbfa_hours > 0 or not args.delta > 0 or args.window < 5:
        raise CliError("--mtbfa-hours and --delta must be > 0, --window >= 5")
    report = calibrate_logs(
        args.logs,
        dbc=args.dbc,
        config=args.config,
        window=args.window,
        delta=args.delta,
        mtbfa_hours=args.mtbfa_hours,
    )
    comment = "from: " + " ".join(Path(p).name for p in args.logs)
    out.write_text(write_calibration(report, comment))
    for row in report.rows():
        if args.json:
            print_json_record(row)
        else:
            unit = row["unit"]
            print(
                f"{row['residual']:<5} μ0 {row['mean']:+.4g} σ {row['sigma']:.4g} "
                f"deadband {row['deadband']:.3g} {unit:<4} "
                f"min detectable {row['min_detectable_change']:.4g} {unit:<4} "
                f"healthy max CUSUM {row['healthy_max_cusum_ratio']:.2f} of h"
            )
    cal = report.calibration
    print(
        f"wrote {out} (window {cal.window} samples, MTBFA {cal.mtbfa_hours:g} h)", file=sys.stderr
    )
    if report.crossed:
        print(
            f"warning: the healthy data cross the new threshold in {', '.join(report.crossed)}",
            file=sys.stderr,
        )
        return 1
    return 0
