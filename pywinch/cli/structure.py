"""``pywinch structure``: structural analysis of the winch and the residual design.

The analysis (faultdiagnosistoolbox, matplotlib) is imported inside :func:`run`, so that
``pywinch`` itself, and the diagnosis service, never load it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pywinch.cli._common import CliError, number

_SENSORS_HELP = (
    "sensor set: '--sensors=-v_a,-v_b' drops (write '=' when the list starts with '-'), "
    "'+T_drum' adds (optional sensors: T_drum F_w omega_m omega_d a_pl, or +<unknown>), "
    "'i_a,i_b,i_c,theta_r' is a complete list; default: the 13 measurements of eq. 4.1"
)


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "structure",
        help="structural analysis: redundancy, MSO, isolability, residual set (JSON design)",
        description=(
            "Structural analysis of the winch's model (thesis ch. 4, resolved): DM "
            "decomposition, redundancy, detectability and isolability under mixed, "
            "derivative and integral causality, MSO sets, the diagnosis service's residual "
            "generators checked against the model, a small set of them reaching the best "
            "isolability they can (derivative causality) with its fault signature and "
            "isolability matrices, and the structural best of any MSO set for comparison. "
            "--format json writes the design file pywinch diagnose loads."
        ),
    )
    parser.add_argument("--sensors", metavar="SPEC", default=None, help=_SENSORS_HELP)
    parser.add_argument(
        "--causality",
        choices=("mixed", "der", "int"),
        default="der",
        help="causality of the model isolability shown in full (default der, what the "
        "service realises; the residual design is always derivative causality)",
    )
    parser.add_argument(
        "--max-derivative",
        type=number("--max-derivative", at_least=0, integer=True),
        default=2,
        metavar="N",
        help="highest derivative of a measurement a residual may need (default 2)",
    )
    parser.add_argument(
        "--max-constraints",
        type=number("--max-constraints", at_least=1, integer=True),
        default=26,
        metavar="N",
        help="largest MSO set the structural best considers (default 26, the thesis's "
        "largest residual r11; the service's generators are used whatever their size)",
    )
    parser.add_argument("--format", choices=("text", "md", "json"), default="text")
    parser.add_argument("--output", "-o", metavar="FILE", default=None, help="write to FILE")
    parser.add_argument("--plot", metavar="DIR", default=None, help="write PNG plots to DIR")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the analysis and print (or write) the report or design."""
    from pywinch.structure.sensors import SensorSpecError, parse_sensor_spec

    try:
        sensors = parse_sensor_spec(args.sensors)
    except SensorSpecError as exc:
        raise CliError(str(exc)) from exc
    if not 0 <= args.max_derivative <= 10:
        raise CliError(f"--max-derivative must be 0..10, not {args.max_derivative}")
    if args.max_constraints < 1:
        raise CliError(f"--max-constraints must be positive, not {args.max_constraints}")
    if not sensors:
        raise CliError("the sensor set is empty")

    from pywinch.structure.design import design_text
    from pywinch.structure.designer import analyse
    from pywinch.structure.report import render

    analysis, design = analyse(sensors, args.max_derivative, args.max_constraints)
    if args.format == "json":
        text = design_text(design)
    else:
        text = render(design, args.format, args.causality)
    if args.output:
        try:
            Path(args.output).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise CliError(f"cannot write {args.output}: {exc.strerror}") from exc
    else:
        sys.stdout.write(text)
    if args.plot:
        from pywinch.structure.plots import plot_all

        try:
            written = plot_all(analysis, design, Path(args.plot))
        except OSError as exc:
            raise CliError(f"cannot write plots to {args.plot}: {exc.strerror}") from exc
        print("plots: " + " ".join(str(p) for p in written), file=sys.stderr)
    return 0
