"""Entry point of the ``pywinch`` program."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from pywinch import __version__
from pywinch.contract import Message
from pywinch.errors import Error

# A command's module (pywinch/cli/<command>.py) is imported only when that command
# runs, so `pywinch decode` does not pay for scipy, matplotlib or the structural toolbox.
_COMMANDS: tuple[tuple[str, str], ...] = (  # (command = its module, summary)
    ("demo", "the HIL loop (plant -> CAN -> diagnosis -> alarms) on the embedded virtual bus"),
    ("plant", "the virtual winch on a python-can bus, in real time"),
    ("simulate", "run a scenario faster than real time into a candump/ASC/BLF log"),
    ("diagnose", "the diagnosis service on a live CAN bus (alarms and heartbeat frames)"),
    ("replay", "run the diagnosis offline over a CAN log and print the alarm timeline"),
    ("campaign", "a fault campaign from a TOML spec: detection, isolation, false-alarm metrics"),
    ("calibrate", "CUSUM thresholds from healthy logs for a target false-alarm rate"),
    ("structure", "structural analysis: redundancy, MSO, isolability, residual set"),
    ("decode", "decode candump/ASC/BLF logs or stdin with the DBC"),
    ("record", "record a CAN bus losslessly to a .log (candump -L), .asc or .blf file"),
    ("plot", "residuals, CUSUM, thresholds, fault onsets and alarm lamps of a log"),
    ("inject", f"send a fault-injection frame ({Message.HIL_FAULT_INJECT}) to the virtual winch"),
    ("ack", f"acknowledge latched diagnosis alarms ({Message.GW_ACK})"),
    ("monitor", "live terminal dashboard: measurements, CUSUM bars, alarm lamps"),
    ("busload", "worst-case bus load of the DBC's cycle times"),
)  # fmt: skip


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; the full options of ``command`` (all commands if None)."""
    parser = argparse.ArgumentParser(
        prog="pywinch",
        description="Hardware-in-the-loop CAN gateway for model-based winch fault diagnosis.",
    )
    parser.add_argument("--version", action="version", version=f"pywinch {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name, summary in _COMMANDS:
        if command is None or command == name:
            importlib.import_module(f"pywinch.cli.{name}").add_parser(subparsers)
        else:
            subparsers.add_parser(name, help=summary)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one subcommand; user errors print one line and exit 2, never a traceback."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in args_list if not a.startswith("-")), "")
    # Only the command that runs is imported; the others are listed by their summaries.
    parser = build_parser(command)
    try:
        # An option's type (cli._common.number) raises a pywinch Error for a value out of
        # range or not finite: the same one line as any other wrong input.
        args = parser.parse_args(args_list)
    except Error as exc:
        print(f"pywinch {command}: error: {exc}", file=sys.stderr)
        return 2
    try:
        status: int = args.func(args)
    except Error as exc:
        print(f"pywinch {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pywinch {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our output went away (e.g. `pywinch decode log | head`).
        sys.stderr.close()
        return 0
    return status


if __name__ == "__main__":
    sys.exit(main())
