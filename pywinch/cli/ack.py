"""``pywinch ack``: acknowledge latched diagnosis alarms (the DBC's GW_Ack frame).

    pywinch ack -c vcan0            acknowledge every latched alarm (ack_mask 0)
    pywinch ack -c vcan0 f3 f7      acknowledge the alarms of f3 and f7 only

The gateway ignores a GW_Ack whose rolling ``ack_counter`` repeats the previous one, so each
call sends the next counter value after the last one this computer sent on that channel
(kept in ``$XDG_STATE_HOME/pywinch/ack-counter.json``, default ``~/.local/state``);
``--counter N`` sets it. The frame is printed with the equivalent ``cansend`` line.
"""

from __future__ import annotations

import argparse
import sys

from pywinch.cli._common import add_bus_arguments, deliver, number
from pywinch.contract import Message
from pywinch.dbc import load_dbc
from pywinch.injection import acknowledge_frame, remember_ack_counter

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "ack",
        help=f"acknowledge latched diagnosis alarms ({Message.GW_ACK})",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "faults", nargs="*", metavar="FAULT", help="faults to acknowledge (default: all latched)"
    )
    parser.add_argument(
        "--counter",
        type=number("--counter", integer=True),
        default=None,
        help="rolling counter value 0..15 (default: next)",
    )
    add_bus_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build, print and send the acknowledge."""
    ack = acknowledge_frame(load_dbc(args.dbc), args.faults, args.channel, args.counter)
    deliver(args, ack.frame)
    if not args.dry_run:
        problem = remember_ack_counter(args.channel, ack.counter)
        if problem is not None:
            print(f"pywinch ack: warning: {problem}", file=sys.stderr)
    return 0
