"""``pywinch decode``: CAN logs (candump, ASC, BLF) or standard input, decoded by the DBC.

Every frame is printed with its line number, time, message and signals with units; frames
the DBC does not explain (unknown identifiers, error frames with their classes, wrong
lengths, remote requests, data cantools cannot decode) and lines that are no frame at all are
printed as such and never stop the run. A summary on standard error counts them all.
Signal values are cantools' decode of the frame, choices shown by name.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Iterator
from typing import Any, TextIO

from pywinch.cli._common import CliError, add_dbc_argument, check_log_path, print_json_record
from pywinch.dbc import load_dbc
from pywinch.decoding import FrameDecoder
from pywinch.logs.reader import LogEntry, detect_format, read_log

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "decode",
        help="decode candump/ASC/BLF logs or stdin with the DBC",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "file",
        nargs="?",
        default="-",
        metavar="FILE|-",
        help="log file: candump -L, default or -t formats, ASC, BLF (.gz too); - or none "
        "for standard input, e.g. `candump -L can0 | pywinch decode -`",
    )
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument(
        "--signals",
        metavar="A,B,…",
        default=None,
        help="only these signals (comma-separated DBC signal names, e.g. i_a,theta_r)",
    )
    parser.add_argument(
        "--csv",
        metavar="OUT",
        default=None,
        help="write one row per decoded frame (time, line, message, one column per signal) "
        "to OUT (- for stdout) instead of printing the frames",
    )
    add_dbc_argument(parser)
    parser.set_defaults(func=run)


#: Files from this size on are decoded in bulk; below it (some 8,000 lines) the frame path
#: is as fast as importing numpy, which the frame path does not need.
_BULK_BYTES = 1 << 18


def _records(
    args: argparse.Namespace, decoder: FrameDecoder
) -> Iterator[str | dict[str, Any] | None]:
    """The log's records in order; a plain candump file printed as text takes the bulk
    path (blocks of frame lines as one str, the other lines' records between them)."""
    source = args.file
    if source != "-" and not args.json and args.csv is None:
        path = check_log_path(source)
        try:
            bulk = path.suffix.lower() != ".gz" and path.stat().st_size >= _BULK_BYTES
            if bulk and detect_format(path) == "candump":
                from pywinch.decoding_bulk import BulkTextDecoder

                yield from BulkTextDecoder(decoder).items(path)
                return
        except OSError as exc:
            raise CliError(f"{source}: {exc.strerror or exc}") from exc
    for entry in _entries(args):
        yield decoder.record(entry)


def _entries(args: argparse.Namespace) -> Iterator[LogEntry]:
    source = args.file
    if source != "-":
        check_log_path(source)
    try:
        entries = read_log(source)
        first = next(entries, None)
    except OSError as exc:
        raise CliError(f"{source}: {exc.strerror or exc}") from exc
    if first is None:
        return
    yield first
    yield from entries


#: Lines without a frame held back before the first frame (then printed as they come).
_HELD_LINES = 1000


def _emit(
    args: argparse.Namespace, decoder: FrameDecoder, rec: dict[str, Any], out: TextIO
) -> None:
    """Print one held record (a malformed line) as the loop would have."""
    if args.csv is not None:
        return
    if args.json:
        print_json_record(rec, out)
    else:
        out.write(decoder.format_text(rec) + "\n")


def _csv_columns(decoder: FrameDecoder) -> list[str]:
    if decoder.signals is not None:
        return decoder.signals
    return list(decoder.units)


def run(args: argparse.Namespace) -> int:
    """Decode the log; the summary goes to stderr (or a last JSON record with --json)."""
    signals = [s.strip() for s in args.signals.split(",") if s.strip()] if args.signals else None
    decoder = FrameDecoder(load_dbc(args.dbc), signals)
    live = args.file == "-"
    out = sys.stdout
    csv_stream: TextIO | None = None
    writer: Any = None
    columns: list[str] = []
    if args.csv is not None:
        if args.csv == "-":
            csv_stream = sys.stdout
        else:
            try:
                csv_stream = open(args.csv, "w", newline="")  # noqa: SIM115 (closed below)
            except OSError as exc:
                raise CliError(f"--csv {args.csv}: {exc.strerror or exc}") from exc
        columns = _csv_columns(decoder)
        writer = csv.writer(csv_stream)
        writer.writerow(["time", "line", "message", *columns])
    interrupted = False
    # Lines that are no frame, held until the first frame: a file with no frame at all is
    # not a CAN log (an error, not a page of "malformed" lines and exit status 0).
    held: list[dict[str, Any]] | None = []
    try:
        for rec in _records(args, decoder):
            if rec is None:
                continue
            if isinstance(rec, str):  # a TextBlock: frame lines (at least one), counted
                if held is not None:
                    pending, held = held, None
                    for early in pending:
                        _emit(args, decoder, early, out)
                out.write(rec)
                continue
            assert isinstance(rec, dict)
            if held is not None:
                if rec["type"] == "malformed" and len(held) < _HELD_LINES:
                    held.append(rec)
                    continue
                pending, held = held, None
                for early in pending:
                    _emit(args, decoder, early, out)
            if writer is not None:
                if rec["type"] == "frame":
                    sig = rec["signals"]
                    writer.writerow(
                        [
                            rec["time"],
                            rec["line"],
                            rec["message"],
                            *(sig.get(c, "") for c in columns),
                        ]
                    )
                continue
            if args.json:
                print_json_record(rec, out)
            else:
                out.write(decoder.format_text(rec) + "\n")
            if live:
                out.flush()
    except KeyboardInterrupt:  # Ctrl-C on a live decode: still give the summary
        interrupted = True
    finally:
        if csv_stream is not None and csv_stream is not sys.stdout:
            csv_stream.close()
    summary = decoder.summary
    if summary.frames == 0 and summary.malformed and not interrupted:
        raise CliError(
            f"{'standard input' if live else args.file}: not a CAN log: none of its "
            f"{summary.malformed} lines is a frame in a format pywinch reads (candump, ASC, BLF)"
        )
    if args.json and writer is None:
        print_json_record(decoder.summary.as_record(), out)
    else:
        out.flush()
        for line in decoder.summary.lines():
            print(f"pywinch decode: {line}" if not line.startswith(" ") else line, file=sys.stderr)
    return 130 if interrupted else 0
