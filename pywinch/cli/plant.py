"""``pywinch plant``: the virtual winch on any python-can interface, in real time.

    pywinch plant -i virtual -c winch [--scenario FILE|NAME] [--params FILE] [--fd]
                  [--time-scale X] [--duration S] [--allow-fault-injection]
                  [--allow-commands] [--stop-on-alarm] [--rt] [--report S] [--json]

The node (what is sent when, what received frames do, the statistics) is the C++ core that
``winch-plant`` runs too (``_core.PlantNode``, cpp/sim/hil_node.hpp), so both put the same
frames on the bus and act the same way; this module is the host: python-can in and out and
the pacing. Tick k is due at t0 + k·tick/time_scale on ``time.monotonic``; the loop sleeps to
that absolute deadline, so a late tick does not shift the later ones. Each tick: read every
frame waiting (at most 512), step the plant, send the frames due (a full transmit queue is
retried until the next tick is due), account the work time, wake-up lateness and overruns.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from types import FrameType

from pywinch.bus import open_bus
from pywinch.cli._common import CliError, add_node_arguments, number, print_json_record
from pywinch.contract import Message, Signal
from pywinch.hil import HostOptions, build_node, load_run_scenario, request_rt, serve

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "plant",
        help="the virtual winch on a python-can bus, in real time",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-i", "--interface", required=True, help="python-can interface")
    parser.add_argument("-c", "--channel", required=True, help="python-can channel")
    parser.add_argument(
        "--scenario", metavar="FILE|NAME", help="scenario TOML or shipped scenario name"
    )
    add_node_arguments(parser)
    parser.add_argument("--fd", action="store_true", help="send CAN FD frames")
    parser.add_argument(
        "--time-scale",
        type=number("--time-scale", at_least=0),
        default=1.0,
        metavar="X",
        help="plant seconds per wall-clock second (default 1; 0 = as fast as possible)",
    )
    parser.add_argument(
        "--duration",
        type=number("--duration", above=0),
        metavar="S",
        help="stop after S s of plant time",
    )
    parser.add_argument(
        "--allow-fault-injection",
        action="store_true",
        help=f"act on {Message.HIL_FAULT_INJECT} frames",
    )
    parser.add_argument(
        "--allow-commands",
        action="store_true",
        help=f"act on {Message.HIL_COMMAND} frames: run, stop, set-points (otherwise counted "
        "and ignored; set-points beyond the plant's limits are refused)",
    )
    parser.add_argument(
        "--stop-on-alarm",
        action="store_true",
        help=f"a latched, unacknowledged {Message.GW_ALARM} brings the winch to a controlled stop",
    )
    parser.add_argument("--rt", action="store_true", help="ask for SCHED_FIFO and mlockall")
    parser.add_argument(
        "--report",
        type=number("--report", at_least=0),
        default=0.0,
        metavar="S",
        help="status line every S s (0: off)",
    )
    parser.add_argument("--json", action="store_true", help="reports and summary as JSON lines")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Open the bus, serve until --duration or Ctrl-C / SIGTERM, print the summary."""
    if args.time_scale < 0:
        raise CliError("--time-scale must be >= 0 (0: as fast as possible)")
    if args.duration is not None and args.duration <= 0:
        raise CliError("--duration must be > 0 s")
    if args.report < 0:
        raise CliError("--report must be >= 0 s")
    sc = load_run_scenario(args.scenario, args.params)
    node = build_node(
        sc,
        allow_fault_injection=args.allow_fault_injection,
        stop_on_alarm=args.stop_on_alarm,
        allow_commands=args.allow_commands,
    )
    opts = HostOptions(args.time_scale, args.duration, args.fd, args.report, args.json)
    bus = open_bus(args.interface, args.channel, fd=args.fd)
    stop = threading.Event()

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    if args.rt:
        request_rt(sys.stderr, opts.prog)
    print(
        f"{opts.prog}: {args.interface} {args.channel} "
        f"({'CAN FD frames' if args.fd else 'classical CAN'}), scenario {sc.name}, "
        f"tick {1e3 * node.tick_s:g} ms, time scale {args.time_scale:g}, fault injection "
        f"{'allowed' if args.allow_fault_injection else 'off'}, commands "
        f"{'allowed' if args.allow_commands else 'off'}, stop on alarm "
        f"{'on' if args.stop_on_alarm else 'off'}",
        file=sys.stderr,
    )
    t0 = time.monotonic()
    try:
        status = serve(bus, node, opts, stop)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        bus.shutdown()
    wall = time.monotonic() - t0
    how = "stopped on an error" if status else ("signalled" if stop.is_set() else "done")
    if args.json:
        stats = node.stats()
        record = {"type": "summary", "status": how, "wall_s": wall, "time": node.time}
        print_json_record(record | {Signal.drive_state: node.state} | stats)
    else:
        print(f"{opts.prog}: {how} after {wall:.3f} s wall clock\n{node.summary()}", end="")
    return status
