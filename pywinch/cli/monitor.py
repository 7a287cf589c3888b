"""``pywinch monitor``: a live terminal dashboard of the winch's bus (80x24, works over SSH).

    pywinch monitor -c can0 [-i socketcan] [--bitrate 1000000] [--duration S] [--once]
                    [--time-scale X] [--design F] [--calibration F] [--config F] [--dbc F]

Runs the diagnosis pipeline of ``pywinch diagnose`` on the frames it receives and shows, four
times a second: the latest measurements with units, every residual's CUSUM as a bar against
its threshold, the alarm lamps (fired residuals, candidate faults, the isolated fault), bus
statistics (frames/s, bus load at --bitrate estimated from the frame lengths with worst-case
bit stuffing, lost frames per sensor message, invalid frames), lost sensors, what a gateway
on the bus reports (GW_Status/GW_Alarm) and the last alarm events.

The monitor is a viewer: it never sends a frame (no GW_Alarm, no GW_Status, no acknowledge),
so it can run beside the real gateway. ``--once`` prints one frame of the dashboard after
``--duration`` seconds (default 5) and exits: a snapshot for a log or a ticket. Ctrl-C
exits cleanly.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from types import FrameType

from rich.console import Console
from rich.live import Live

from pywinch.bus import BusError
from pywinch.cli._common import CliError, number
from pywinch.cli._diagnosis import add_design_arguments, print_not_computed
from pywinch.diagnosis.config import build_session
from pywinch.diagnosis.live import settle_heap
from pywinch.link import describe, open_link
from pywinch.monitor_view import (
    BusCounter,
    MonitorState,
    fault_descriptions,
    render,
    snapshot,
    watch,
)

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "monitor",
        help="live terminal dashboard: measurements, CUSUM bars, alarm lamps, bus statistics",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-c", "--channel", required=True, help="channel (can0, vcan0, …)")
    parser.add_argument("-i", "--interface", default="socketcan",
                        help="python-can interface (default socketcan)")  # fmt: skip
    parser.add_argument(
        "--bitrate",
        type=number("--bitrate", above=0, integer=True),
        default=1_000_000,
        help="the bus's bit rate for the load estimate (default 1000000); the "
        "interface is not reconfigured",
    )
    parser.add_argument(
        "--duration",
        type=number("--duration", above=0),
        default=None,
        metavar="S",
        help="stop after S seconds (with --once: when to take the snapshot, default 5)",
    )
    parser.add_argument("--once", action="store_true",
                        help="print one dashboard after --duration seconds and exit")  # fmt: skip
    parser.add_argument(
        "--time-scale",
        type=number("--time-scale", above=0),
        default=1.0,
        metavar="X",
        help="plant time per wall-clock second of a time-scaled virtual winch "
        "(stretches the sensor timeouts)",
    )
    add_design_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Show the dashboard until Ctrl-C/SIGTERM/--duration (or print one with --once)."""
    if args.duration is not None and args.duration <= 0:
        raise CliError("--duration must be > 0")
    if not args.time_scale > 0:
        raise CliError("--time-scale must be > 0")
    if args.bitrate <= 0:
        raise CliError("--bitrate must be > 0")
    session, _ = build_session(args)
    print_not_computed("monitor", session)
    fault_descriptions()  # load now, not in the first refresh
    settle_heap()  # before the bus is opened: no frame waits in the socket for it
    try:
        # the bus's changes are on the dashboard (BUS: …) and in the summary, not printed
        # over the screen
        bus = open_link(args.interface, args.channel)
    except BusError as exc:
        raise CliError(str(exc)) from None
    counter = BusCounter(session.db)
    source = f"{args.interface}:{args.channel}"
    stop = {"flag": False}

    def handler(signum: int, frame: FrameType | None) -> None:
        stop["flag"] = True

    old = signal.signal(signal.SIGTERM, handler)
    console = Console()
    last: MonitorState | None = None
    try:
        if args.once:
            last = watch(
                bus, session, counter, duration=args.duration or 5.0,
                should_stop=lambda: stop["flag"], source=source, bitrate=args.bitrate,
            )  # fmt: skip
            console.print(render(last))
            return 0
        with Live(console=console, screen=True, auto_refresh=False, transient=True) as live:

            def show(state: MonitorState) -> None:
                live.update(render(state), refresh=True)

            try:
                last = watch(bus, session, counter, duration=args.duration,
                             should_stop=lambda: stop["flag"], on_refresh=show, source=source,
                             bitrate=args.bitrate)  # fmt: skip
            except KeyboardInterrupt:  # Ctrl-C: a clean exit, with the last dashboard
                last = snapshot(session, counter, time.monotonic(), source=source,
                                bitrate=args.bitrate)  # fmt: skip
    finally:
        bus.shutdown()
        signal.signal(signal.SIGTERM, old)
    if last is not None:
        console.print(render(last))
    st = session.diag.assembler.stats
    iso = session.diag.isolation()
    trouble = describe(bus.stats)
    print(f"pywinch monitor: {counter.total} frames, {st.samples} samples; lost {st.lost}, "
          f"invalid {st.invalid}; state {iso.outcome_name} {', '.join(iso.candidates)}".rstrip()
          + (f"; bus: {trouble}" if trouble else ""), file=sys.stderr)  # fmt: skip
    return 0
