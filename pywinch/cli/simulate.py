"""``pywinch simulate``: a scenario faster than real time, every frame into a CAN log.

    pywinch simulate SCENARIO -o run.log [--duration S] [--params FILE] [--channel vcan0]
                     [--force] [--no-fault-frames] [--json]

The frames are those the virtual winch would have sent on the bus (the same C++ node as
``winch-plant`` and ``pywinch plant``: sensor frames at their DBC cycle times with rolling
counters, Drive_Status, HIL_PlantStats), with plant timestamps (seconds from the start).
Each fault of the scenario is written as the HIL_FaultInject frame that would inject it,
at its onset (onset delay 0), ahead of that tick's sensor frames. The writer is
python-can's, chosen by the file suffix: ``.log`` is candump ``-L`` (what ``canplayer``
replays; the channel name is ``--channel``), ``.asc`` Vector ASC, ``.blf`` Vector BLF.
An existing output file is kept unless ``--force``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pywinch.cli._common import CliError, add_node_arguments, number, print_json_record
from pywinch.contract import Message
from pywinch.hil import simulate_to_log

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "simulate",
        help="run a scenario faster than real time into a candump/ASC/BLF log",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("scenario", help="scenario TOML file or shipped scenario name")
    parser.add_argument("-o", "--output", required=True, help="log file: .log, .asc or .blf")
    parser.add_argument(
        "--duration",
        type=number("--duration", above=0),
        metavar="S",
        help="plant seconds to simulate",
    )
    add_node_arguments(parser)
    parser.add_argument("--channel", default="vcan0", help="channel name in a .log (vcan0)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")
    parser.add_argument(
        "--no-fault-frames",
        action="store_true",
        help=f"do not write the scenario's faults as {Message.HIL_FAULT_INJECT} frames",
    )
    parser.add_argument("--json", action="store_true", help="the summary as one JSON object")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the log and print a summary."""
    output = Path(args.output)
    if output.exists() and not args.force:
        raise CliError(f"{output} exists (use --force to overwrite it)")
    if output.parent and not output.parent.is_dir():
        raise CliError(f"{output.parent}: no such directory")
    record = simulate_to_log(
        args.scenario,
        output,
        duration=args.duration,
        params_file=args.params,
        channel=args.channel,
        fault_frames=not args.no_fault_frames,
    )
    if args.json:
        print_json_record(record)
        return 0
    speed = record["speed_vs_real_time"]
    print(
        f"pywinch simulate: {record['scenario']}: {record['plant_time']:.3f} s of plant time in "
        f"{record['wall_s']:.2f} s ({speed:.1f}x real time), {record['frames']} frames to "
        f"{output} ({record['format']})"
    )
    for ident, n in record["frames_per_id"].items():
        print(f"  {ident} {n}")
    work = record["work_us"]
    print(
        f"tick work [us]: p50 {work['p50_us']:.0f}  p99 {work['p99_us']:.0f}  "
        f"max {work['max_us']:.0f}"
    )
    return 0
