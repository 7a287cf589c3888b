"""``pywinch busload``: worst-case bus load of a DBC's cycle times."""

from __future__ import annotations

import argparse
from dataclasses import asdict

from pywinch.busload import compute_busload
from pywinch.cli._common import CliError, number, print_json_record
from pywinch.dbc import DbcError, load_dbc


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "busload",
        help="worst-case bus load of the DBC's cycle times (classical CAN, bit stuffing)",
        description=(
            "Worst-case load (with bit stuffing) of every message of a DBC at its "
            "GenMsgCycleTime, or at its GenMsgDelayTime for event messages."
        ),
    )
    parser.add_argument("dbc", nargs="?", default=None, help="DBC file (default: packaged)")
    parser.add_argument(
        "--bitrate",
        type=number("--bitrate", integer=True),
        default=1_000_000,
        help="bit rate in bit/s (default 1000000)",
    )
    parser.add_argument(
        "--limit",
        type=number("--limit", above=0),
        default=70.0,
        help="load limit in %% to check against (default 70)",
    )
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the load per message and in total; exit 1 when over ``--limit``."""
    if args.bitrate <= 0:
        raise CliError(f"--bitrate must be positive, not {args.bitrate}")
    try:
        result = compute_busload(load_dbc(args.dbc), bitrate=args.bitrate)
    except DbcError as exc:
        raise CliError(str(exc)) from exc
    total_pct = 100.0 * result.load
    over = total_pct > args.limit
    if args.json:
        for row in result.messages:
            record = asdict(row)
            record["load_percent"] = 100.0 * row.load
            print_json_record({"type": "message", **record})
        print_json_record(
            {
                "type": "total",
                "bitrate": result.bitrate,
                "frames_per_s": result.frames_per_s,
                "bits_per_s": result.bits_per_s,
                "load_percent": total_pct,
                "limit_percent": args.limit,
                "within_limit": not over,
            }
        )
        return 1 if over else 0
    print(
        f"{'id':>6} {'message':<22} {'dlc':>3} {'type':<8} {'period':>9} "
        f"{'bits':>4} {'frames/s':>9} {'kbit/s':>8} {'load':>7}"
    )
    for row in result.messages:
        ident = f"0x{row.frame_id:X}"
        period = f"{row.period_s * 1000:g} ms"
        print(
            f"{ident:>6} {row.name:<22} {row.length:>3} {row.send_type:<8} {period:>9} "
            f"{row.frame_bits:>4} {row.frames_per_s:>9.1f} {row.bits_per_s / 1000:>8.2f} "
            f"{100 * row.load:>6.2f}%"
        )
    print(
        f"total: {result.frames_per_s:.0f} frames/s, {result.bits_per_s / 1000:.2f} kbit/s "
        f"of {result.bitrate / 1000:g} kbit/s = {total_pct:.2f}% worst case "
        f"({'within' if not over else 'OVER'} the {args.limit:g}% limit)"
    )
    return 1 if over else 0
