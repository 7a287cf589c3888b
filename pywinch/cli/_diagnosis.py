"""Options shared by ``pywinch diagnose``, ``replay``, ``plot``, ``monitor``."""

from __future__ import annotations

import argparse
import sys

from pywinch.cli._common import add_dbc_argument
from pywinch.diagnosis.session import DiagnosisSession

__all__ = ["add_design_arguments", "print_not_computed"]


def print_not_computed(command: str, session: DiagnosisSession) -> None:
    """Say on standard error which residuals a reduced sensor set leaves out (never silent)."""
    note = session.not_computed_note()
    if note is not None:
        print(f"pywinch {command}: {note}", file=sys.stderr)


def add_design_arguments(parser: argparse.ArgumentParser, calibration: bool = True) -> None:
    """--dbc, --design, --config (and --calibration)."""
    add_dbc_argument(parser)
    parser.add_argument(
        "--design",
        metavar="FILE",
        default=None,
        help="residual set and fault signature matrix (default: the shipped "
        "pywinch/data/structure_design.json, made by pywinch structure)",
    )
    parser.add_argument(
        "--config",
        metavar="FILE",
        default=None,
        help="diagnosis config (TOML): [model] overrides, measurements = [...], "
        "[signals]/[counters] to map a vendor DBC (--dbc) onto the winch's measurements",
    )
    if calibration:
        parser.add_argument(
            "--calibration",
            metavar="FILE",
            default=None,
            help="CUSUM calibration (default: the shipped one for the default plant)",
        )
