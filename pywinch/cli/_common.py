"""Helpers shared by the subcommands (the only module besides ``_diagnosis`` that they
share: a subcommand never imports another)."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from pywinch.errors import UsageError
from pywinch.jsonl import print_json_record
from pywinch.logs.reader import check_log_path

if TYPE_CHECKING:
    from pywinch.injection import HandFrame

__all__ = [
    "CliError",
    "add_bus_arguments",
    "add_dbc_argument",
    "add_node_arguments",
    "check_log_path",
    "deliver",
    "number",
    "print_json_record",
]


#: A user-facing error: printed as ``pywinch CMD: error: ...`` with exit status 2.
CliError = UsageError


def number(
    flag: str,
    *,
    above: float | None = None,
    at_least: float | None = None,
    at_most: float | None = None,
    integer: bool = False,
) -> Callable[[str], float]:
    """The ``type=`` of a numeric option: the text as a finite float (an int with
    ``integer``) within the bounds, else a :class:`UsageError` naming ``flag`` (the CLI prints
    it as one line, exit status 2). ``nan``, ``inf`` and ``1e999`` are never accepted: an
    option that is not a finite number makes no decision anyone can rely on."""

    def convert(text: str) -> float:
        try:
            value: float = int(text, 0) if integer else float(text)
        except ValueError:
            what = "an integer" if integer else "a number"
            raise UsageError(f"{flag}: {text!r} is not {what}") from None
        if not math.isfinite(value):
            raise UsageError(f"{flag}: {text} is not a finite number")
        if above is not None and not value > above:
            raise UsageError(f"{flag} must be > {above:g}, not {text}")
        if at_least is not None and not value >= at_least:
            raise UsageError(f"{flag} must be >= {at_least:g}, not {text}")
        if at_most is not None and not value <= at_most:
            raise UsageError(f"{flag} must be <= {at_most:g}, not {text}")
        return value

    convert.__name__ = "int" if integer else "float"  # what argparse's messages call it
    return convert


def add_dbc_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--dbc FILE`` (default: the packaged dbc/winch.dbc)."""
    parser.add_argument(
        "--dbc",
        metavar="FILE",
        default=None,
        help="DBC file (default: the bus contract shipped with pywinch, dbc/winch.dbc)",
    )


def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    """The options both ``plant`` and ``simulate`` take for the scenario."""
    parser.add_argument(
        "--params", metavar="FILE", help="parameter overrides (TOML: [params] or top-level keys)"
    )


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """-c/--channel, -i/--interface, --dry-run, --json and --dbc (``inject``, ``ack``)."""
    parser.add_argument("-c", "--channel", required=True, help="channel, e.g. can0 or vcan0")
    parser.add_argument(
        "-i", "--interface", default="socketcan", help="python-can interface (default socketcan)"
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="print the frame and cansend line, do not send"
    )
    parser.add_argument("--json", action="store_true", help="one JSON object")
    add_dbc_argument(parser)


def deliver(args: argparse.Namespace, frame: HandFrame) -> None:
    """Send ``frame`` unless --dry-run; print it (with its note) and its cansend line."""
    # python-can and cantools' encoder only for the commands that send (inject, ack).
    from pywinch.injection import cansend_line, send_frame

    msg = frame.msg
    line = cansend_line(args.channel, msg)
    if not args.dry_run:
        send_frame(args.interface, args.channel, msg)
    if args.json:
        print_json_record(
            {
                "type": "sent" if not args.dry_run else "dry_run",
                "message": frame.name,
                "id": line.split()[2].split("#")[0],
                "data": bytes(msg.data).hex().upper(),
                "signals": frame.signals,
                "cansend": line,
                "channel": args.channel,
                "interface": args.interface,
            }
        )
        return
    print(f"# {frame.describe()}{frame.note}")
    print(line)
    status = "not sent (--dry-run)" if args.dry_run else f"sent on {args.interface} {args.channel}"
    print(f"pywinch {args.command}: {status}; the cansend line above sends the same frame",
          file=sys.stderr)  # fmt: skip
