"""``pywinch diagnose``: the diagnosis service, live on a CAN bus.

Reads the winch's sensor frames with python-can (any interface; SocketCAN in the field),
runs residuals, CUSUM and isolation, and sends GW_Alarm (while an alarm is active) and
GW_Status (heartbeat) frames. ``--listen-only`` sends nothing at all: use it for a first
connection to a real drive's bus. GW_Ack frames on the bus acknowledge latched alarms.
The service survives the bus: an interface taken down or deleted, bus-off, a full transmit
queue (ENOBUFS) or receive-queue overflows are retried (the interface reopened) and
reported on stderr, one line per change; GW_Status says degraded meanwhile, and the
samples of an outage are lost, never a fault.
``--coverage`` prints, for the measurements configured, which residuals can be computed
and which faults are then detectable and isolable, and exits.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from types import FrameType

from pywinch.bus import BusError
from pywinch.cli._common import CliError, number, print_json_record
from pywinch.cli._diagnosis import add_design_arguments, print_not_computed
from pywinch.contract import Message
from pywinch.diagnosis.alarms import AlarmEvent
from pywinch.diagnosis.config import build_session, coverage
from pywinch.diagnosis.live import run_live, settle_heap
from pywinch.link import describe, open_link

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "diagnose",
        help="the diagnosis service on a live CAN bus (alarms and heartbeat frames)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-i", "--interface", default="socketcan", help="python-can interface")
    parser.add_argument("-c", "--channel", default=None, help="channel (vcan0, can0, …)")
    add_design_arguments(parser)
    parser.add_argument("--listen-only", action="store_true", help="never send a frame")
    parser.add_argument(
        "--duration", type=number("--duration", above=0), default=None, help="stop after S seconds"
    )
    parser.add_argument(
        "--time-scale",
        type=number("--time-scale", above=0),
        default=1.0,
        metavar="X",
        help="plant time per wall-clock second of a time-scaled virtual winch "
        "(winch-plant --time-scale X); stretches the sensor timeouts",
    )
    parser.add_argument(
        "--coverage",
        action="store_true",
        help="print detectable/isolable faults for the configured measurements",
    )
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.set_defaults(func=run)


def _print_event(ev: AlarmEvent, as_json: bool, faults: tuple[str, ...]) -> None:
    if as_json:
        print_json_record(
            {
                "type": "alarm",
                "time": ev.time,
                "event": ev.kind,
                "residuals": list(ev.residuals),
                "isolation": ev.isolation.outcome_name,
                "candidates": list(ev.isolation.candidates),
                "candidate_mask": ev.isolation.mask(faults),
                "sensors": list(ev.sensors),
                **ev.isolation.ranking_record(),
            }
        )
        sys.stdout.flush()  # a live event, for whoever reads the pipe now
    else:
        what = ", ".join(ev.isolation.candidates) or "-"
        sensors = f" sensors {', '.join(ev.sensors)}" if ev.sensors else ""
        if ev.isolation.leading is not None:
            sensors += f" {ev.isolation.ranking_text()}"
        print(
            f"{ev.time:.3f} {ev.kind}: residuals {','.join(ev.residuals) or '-'} "
            f"{ev.isolation.outcome_name} candidates {what}{sensors}",
            flush=True,
        )


def run(args: argparse.Namespace) -> int:
    """Run the service until SIGINT/SIGTERM or --duration."""
    if args.coverage:
        cov = coverage(args)
        if args.json:
            print_json_record({"type": "coverage", **cov})
        else:
            print(f"measurements: {' '.join(cov['measurements'])}")
            print(f"residuals computed: {' '.join(cov['residuals']) or '-'}")
            print(f"residuals not computable: {' '.join(cov['not_computable']) or '-'}")
            print(f"detectable faults: {' '.join(cov['detectable']) or '-'}")
            print(f"not detectable: {' '.join(cov['not_detectable']) or '-'}")
            print(f"isolable faults: {' '.join(cov['isolable']) or '-'}")
            for g in cov["groups"]:
                print(f"fault group (not isolable from each other): {' '.join(g)}")
            for f, conds in cov["not_visible"].items():
                print(f"{f}: not visible when {', '.join(conds)} (detected once that changes)")
            for split in cov["feature_split"]:
                print(
                    f"{split['bearing']} features tell {' '.join(split['faults'])} apart "
                    f"when {split['when']}"
                )
        return 0
    if args.channel is None:
        raise CliError("-c/--channel is required (e.g. -c vcan0)")
    if args.duration is not None and args.duration <= 0:
        raise CliError("--duration must be > 0")
    if not args.time_scale > 0:
        raise CliError("--time-scale must be > 0")
    session, design = build_session(args)
    print_not_computed("diagnose", session)
    stop = {"flag": False}

    def handler(signum: int, frame: FrameType | None) -> None:
        stop["flag"] = True

    def report(line: str) -> None:
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime())
        print(f"pywinch diagnose: {stamp}Z {line}", file=sys.stderr, flush=True)
        if args.json:
            print_json_record({"type": "bus", "time": time.time(), "message": line})
            sys.stdout.flush()

    settle_heap()  # before the bus is opened: no frame waits in the socket for it
    old = signal.signal(signal.SIGTERM, handler)
    try:
        bus = open_link(args.interface, args.channel, report=report)
    except BusError as exc:
        signal.signal(signal.SIGTERM, old)
        raise CliError(str(exc)) from None
    mode = "listen-only" if args.listen_only else f"sending {Message.GW_ALARM}/{Message.GW_STATUS}"
    print(
        f"pywinch diagnose on {args.interface}:{args.channel} ({mode}); residuals "
        f"{' '.join(session.diag.residuals)}",
        file=sys.stderr,
        flush=True,
    )
    try:
        n = run_live(
            session,
            bus,
            listen_only=args.listen_only,
            duration=args.duration,
            on_event=lambda ev: _print_event(ev, args.json, design.faults),
            should_stop=lambda: stop["flag"],
        )
    except KeyboardInterrupt:
        n = session.diag.assembler.stats.frames
    finally:
        bus.shutdown()
        signal.signal(signal.SIGTERM, old)
    st = session.diag.assembler.stats
    iso = session.diag.isolation()
    sent = (
        "sent nothing (listen-only)"
        if args.listen_only
        else f"sent {sum(session.sent_count.values())} frames"
    )
    acks = session.alarms.acks
    ack_line = (
        f"; acks {acks.received}: cleared {acks.cleared}, refused {acks.refused_held} held + "
        f"{acks.refused_storm} in {acks.storms} storm(s), duplicates {acks.ignored}"
        if acks.received
        else ""
    )
    status = session.status()
    trouble = describe(bus.stats)
    gaps = (
        f"; bus gaps {status.bus_gaps} ({status.gap_samples} samples lost)"
        if status.bus_gaps
        else ""
    )
    print(
        f"received {n} frames, {st.samples} samples; lost {st.lost}, invalid {st.invalid}; "
        f"{sent}; state {iso.outcome_name} "
        f"{', '.join(iso.candidates)}{ack_line}".rstrip()
        + (f"; bus: {trouble}" if trouble else "")
        + gaps,
        file=sys.stderr,
    )
    if args.json:
        s = bus.stats
        print_json_record(
            {
                "type": "summary",
                "frames": n,
                "samples": st.samples,
                "lost": st.lost,
                "invalid": st.invalid,
                "state": iso.outcome_name,
                "candidates": list(iso.candidates),
                "bus_outages": s.outages,
                "bus_outage_s": s.outage_s,
                "bus_reopened": s.reopened,
                "bus_off": s.bus_off,
                "frames_not_sent": s.send_failed,
                "frames_dropped": s.rx_dropped,
                "bus_gaps": status.bus_gaps,
                "gap_samples": status.gap_samples,
            }
        )
    return 0
