"""``pywinch inject``: send the DBC's fault-injection frame (HIL_FaultInject) by fault name.

    pywinch inject -c vcan0 f3 --mode offset --value 0.5 [--onset 2] [--ramp 10]
    pywinch inject -c vcan0 --clear f3

The frame is encoded by cantools from the DBC (range-checked), decoded back and printed,
with the ``cansend`` line that sends the identical frame with can-utils only. The virtual
winch accepts it only when started with --allow-fault-injection.
"""

from __future__ import annotations

import argparse

from pywinch.cli._common import add_bus_arguments, deliver, number
from pywinch.contract import Message
from pywinch.dbc import load_dbc
from pywinch.injection import fault_injection_frame

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "inject",
        help=f"send a fault-injection frame ({Message.HIL_FAULT_INJECT}) to the virtual winch",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("fault", nargs="?", metavar="FAULT", help="fault name, f1 … f15")
    parser.add_argument("--clear", metavar="FAULT", default=None, help="clear FAULT instead")
    parser.add_argument(
        "--mode",
        default=None,
        help="offset (add the value), scale (multiply by it) or set (replace by it)",
    )
    parser.add_argument(
        "--value",
        type=number("--value"),
        default=None,
        help="fault magnitude in the faulted quantity's unit",
    )
    parser.add_argument(
        "--onset",
        type=number("--onset", at_least=0),
        default=0.0,
        metavar="S",
        help="onset delay in s (0.1 s steps)",
    )
    parser.add_argument(
        "--ramp",
        type=number("--ramp", at_least=0),
        default=None,
        metavar="S",
        help="ramp the fault in linearly over S seconds (0.1 s steps) instead of a step",
    )
    add_bus_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build, print and send the frame."""
    frame = fault_injection_frame(
        load_dbc(args.dbc),
        args.fault,
        mode=args.mode,
        value=args.value,
        onset=args.onset,
        ramp=args.ramp,
        clear=args.clear,
    )
    deliver(args, frame)
    return 0
