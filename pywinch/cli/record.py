"""``pywinch record``: lossless recording of a CAN bus to a candump ``.log``, ``.asc`` or ``.blf``.

The bus is read through python-can; python-can's writers write the file (chosen by the
suffix). Unlike python-can's own ``can.logger``, which loses what its writer still buffers
when it gets SIGTERM, this recorder stops on SIGTERM, SIGINT and SIGHUP (an SSH session
that drops) by ending its receive loop, then takes every frame still queued in the socket,
and closes the writer properly; it flushes the file at least every 0.2 s while recording.
The frame count at exit is what was written.

The writers are pywinch.logs.writer's (candump -L as candump writes it, ASC, BLF); the
recording loop is pywinch.logs.recorder's.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Any

from pywinch.bus import BusError
from pywinch.cli._common import CliError, number
from pywinch.link import describe, open_link
from pywinch.logs.recorder import record
from pywinch.logs.writer import LOG_SUFFIXES, open_writer

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "record",
        help="record a CAN bus losslessly to a .log (candump -L), .asc or .blf file",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-c", "--channel", required=True, help="channel, e.g. can0 or vcan0")
    parser.add_argument(
        "-i", "--interface", default="socketcan", help="python-can interface (default socketcan)"
    )
    parser.add_argument("out", metavar="OUT.log|.asc|.blf", help="file to write")
    parser.add_argument(
        "--duration",
        type=number("--duration"),
        default=None,
        metavar="S",
        help="stop after S seconds",
    )
    parser.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Record until SIGINT/SIGTERM/SIGHUP or ``--duration``; print the frame count at exit."""
    out = Path(args.out)
    if out.suffix.lower() not in LOG_SUFFIXES:
        raise CliError(
            f"{out}: unknown log format {out.suffix!r}; use one of {', '.join(LOG_SUFFIXES)}"
        )
    if args.duration is not None and not args.duration > 0:
        raise CliError(f"--duration must be positive, not {args.duration}")
    if out.is_dir():
        raise CliError(f"{out} is a directory")
    if out.exists() and not args.force:
        raise CliError(f"{out} exists; not overwriting it (use --force, or another name)")
    if not out.parent.is_dir():
        raise CliError(f"{out.parent} is not a directory")
    config: dict[str, Any] = {"fd": True} if args.interface == "socketcan" else {}
    stop_signal: list[str] = []

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        stop_signal.append(signal.Signals(signum).name)

    handled = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    previous = {s: signal.signal(s, on_signal) for s in handled}

    def report(line: str) -> None:
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime())
        print(f"pywinch record: {stamp}Z {line}", file=sys.stderr, flush=True)

    try:
        try:
            link = open_link(args.interface, args.channel, report=report, **config)
        except BusError as exc:
            raise CliError(str(exc)) from None
        try:
            try:
                writer = open_writer(out)
            except OSError as exc:
                raise CliError(f"{out}: {exc.strerror or exc}") from exc
            print(
                f"pywinch record: recording {args.interface} {args.channel} to {out}; "
                "stop with Ctrl-C",
                file=sys.stderr,
                flush=True,
            )
            result = record(link, writer, lambda: bool(stop_signal), args.duration)
        finally:
            link.shutdown()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if stop_signal:
        result.stopped_by = stop_signal[0]
    errors = f" ({result.error_frames} error frames)" if result.error_frames else ""
    trouble = describe(result.bus)
    why = f", stopped by {result.stopped_by}" if result.stopped_by else ""
    why += f"; bus: {trouble}" if trouble else ""
    print(
        f"pywinch record: {result.frames} frames{errors} written to {out} "
        f"in {result.duration_s:.1f} s{why}",
        file=sys.stderr,
        flush=True,
    )
    if result.failure is not None:
        print(f"pywinch record: error: {result.failure}", file=sys.stderr)
        return 1
    return 0
