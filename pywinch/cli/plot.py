"""``pywinch plot``: the diagnosis of a log as one figure (PNG, SVG or PDF), headless.

    pywinch plot run.log [-o out.png] [--residuals r9,r7] [--no-cusum] [--cusum-scale linear]
                 [--signals i_a,theta_r] [--force] [--design F] [--calibration F] [--config F]

Replays the log through the same pipeline as ``pywinch replay`` and draws, per residual,
the window means with the healthy band μ0 ± (q + δσ) and the CUSUM statistic against its
threshold h, fault onsets (the HIL_FaultInject frames in the log) and alarms as vertical
lines, the decoded signals asked for, and the alarm lamp panel: which residuals fired and
which fault was isolated. Uses matplotlib's Agg canvas only: no display needed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pywinch.cli._common import CliError, check_log_path, number
from pywinch.cli._diagnosis import add_design_arguments
from pywinch.plots import plot_log, save_figure

__all__ = ["SUFFIXES", "add_parser", "run"]

#: Figure formats, by suffix.
SUFFIXES = (".png", ".svg", ".pdf")


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "plot",
        help="residuals, CUSUM, thresholds, fault onsets and alarm lamps of a log, as a PNG/SVG",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("log", help="candump (-L or default format), .asc or .blf log")
    parser.add_argument("-o", "--output", default=None,
                        help="figure file, .png, .svg or .pdf (default: the log's name with "
                        ".png)")  # fmt: skip
    parser.add_argument("--residuals", default=None, metavar="r9,r7,...",
                        help="residuals to draw, comma-separated (default: every residual "
                        "of the design that can be computed)")  # fmt: skip
    parser.add_argument("--cusum", action=argparse.BooleanOptionalAction, default=True,
                        help="draw the CUSUM panels (default on; --no-cusum for residuals "
                        "only)")  # fmt: skip
    parser.add_argument("--cusum-scale", choices=("log", "linear"), default="log",
                        help="CUSUM axis: log (symmetric log, linear below 1; default) or "
                        "linear")  # fmt: skip
    parser.add_argument("--signals", default=None, metavar="i_a,theta_r,...",
                        help="decoded signals to draw below the residuals, "
                        "comma-separated")  # fmt: skip
    parser.add_argument("--title", default=None, help="figure title (default: the log's name)")
    parser.add_argument(
        "--dpi",
        type=number("--dpi", above=0, at_most=2400),
        default=80.0,
        help="PNG resolution (default 80)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing figure")
    add_design_arguments(parser)
    parser.set_defaults(func=run)


def _names(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    return list(dict.fromkeys(names))


def _output(args: argparse.Namespace, log: Path) -> Path:
    out = Path(args.output) if args.output else log.with_suffix(".png")
    if out.suffix.lower() not in SUFFIXES:
        raise CliError(
            f"{out}: unknown figure format '{out.suffix}' (one of {', '.join(SUFFIXES)})"
        )
    if out.exists() and not args.force:
        raise CliError(f"{out} exists (use --force to overwrite it)")
    if not out.parent.is_dir():
        raise CliError(f"{out.parent}: no such directory")
    if out.resolve() == log.resolve():
        raise CliError(f"{out}: is the log itself")
    return out


def run(args: argparse.Namespace) -> int:
    """Replay the log, draw the figure, write it; exit status 0."""
    log = check_log_path(args.log)
    out = _output(args, log)
    if not args.dpi > 0:
        raise CliError("--dpi must be > 0")
    data, fig = plot_log(
        log,
        args,
        residuals=_names(args.residuals),
        signals=_names(args.signals),
        title=args.title,
        cusum=args.cusum,
        cusum_scale=args.cusum_scale,
        dpi=args.dpi,
    )
    save_figure(fig, out, args.dpi)
    lamps = data.lamps
    what = lamps.outcome + (f" {', '.join(lamps.candidates)}" if lamps.candidates else "")
    fired = ",".join(r for r in lamps.residuals if r in lamps.fired) or "none"
    print(f"pywinch plot: {out}: {len(data.residuals)} residuals"
          f"{' with CUSUM' if args.cusum else ''}, {len(data.signals)} signals, "
          f"{sum(1 for m in data.markers if m.kind == 'onset')} fault onsets; fired {fired}; "
          f"result {what}")  # fmt: skip
    return 0
