"""``pywinch plant``: the virtual winch on any python-can interface, in real time.

    pywinch plant -i virtual -c winch [--scenario FILE|NAME] [--params FILE] [--fd]
                  [--time-scale X] [--duration S] [--allow-fault-injection]
                  [--stop-on-alarm] [--rt] [--report S] [--json]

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
import ctypes
import errno
import json
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from types import FrameType
from typing import Any, TextIO

import can

from pywinch import _core
from pywinch.bus import open_bus
from pywinch.cli._common import CliError, print_json_record
from pywinch.plant import (
    FAULT_MODES,
    FAULT_SHAPES,
    FAULTS,
    PlantError,
    Scenario,
    load_params,
    load_scenario,
)

__all__ = [
    "HostOptions",
    "InterfaceGoneError",
    "add_node_arguments",
    "add_parser",
    "build_node",
    "load_run_scenario",
    "run",
    "serve",
]

_MAX_RX_PER_TICK = 512
_RT_PRIORITY = 80
_GONE = {errno.ENODEV, errno.ENXIO}


class InterfaceGoneError(Exception):
    """The bus's interface disappeared: the plant cannot go on."""


@dataclass
class HostOptions:
    """How the host paces and reports (the node's own options go to :func:`build_node`)."""

    time_scale: float = 1.0
    duration: float | None = None  # plant seconds; None: until stopped
    fd: bool = False
    report: float = 0.0  # wall-clock seconds between status lines; 0: none
    json: bool = False
    prog: str = "pywinch plant"


def load_run_scenario(scenario: str | None, params_file: str | None) -> Scenario:
    """The scenario to run (default: lower_hoist, no faults) with parameter overrides."""
    try:
        sc = load_scenario(scenario) if scenario else Scenario(name="default")
        if params_file:
            sc.params = dict(sc.params) | load_params(params_file)
    except PlantError as exc:
        raise CliError(str(exc)) from exc
    return sc


def build_node(
    sc: Scenario, *, allow_fault_injection: bool = False, stop_on_alarm: bool = False
) -> _core.PlantNode:
    """The C++ node for a scenario; raises :class:`CliError` for what the core rejects."""
    faults = [
        (
            FAULTS[e.fault].number,
            FAULT_MODES.index(e.mode),
            e.value,
            e.onset,
            FAULT_SHAPES.index(e.shape),
            e.ramp_time,
        )
        for e in sc.faults
    ]
    try:
        return _core.PlantNode(
            dict(sc.params),
            sc.seed,
            sc.noise,
            dict(sc.profile),
            faults,
            allow_fault_injection,
            stop_on_alarm,
        )
    except ValueError as exc:
        raise CliError(f"scenario {sc.name}: {exc}") from exc


def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    """The options both ``plant`` and ``simulate`` take for the scenario."""
    parser.add_argument(
        "--params", metavar="FILE", help="parameter overrides (TOML: [params] or top-level keys)"
    )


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
        type=float,
        default=1.0,
        metavar="X",
        help="plant seconds per wall-clock second (default 1; 0 = as fast as possible)",
    )
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S s of plant time")
    parser.add_argument(
        "--allow-fault-injection", action="store_true", help="act on HIL_FaultInject frames"
    )
    parser.add_argument(
        "--stop-on-alarm",
        action="store_true",
        help="a latched, unacknowledged GW_Alarm brings the winch to a controlled stop",
    )
    parser.add_argument("--rt", action="store_true", help="ask for SCHED_FIFO and mlockall")
    parser.add_argument(
        "--report", type=float, default=0.0, metavar="S", help="status line every S s (0: off)"
    )
    parser.add_argument("--json", action="store_true", help="reports and summary as JSON lines")
    parser.set_defaults(func=run)


def _tight_timer_slack() -> None:
    """The kernel may defer a normal thread's timer by up to its slack (50 µs by default)
    to batch wake-ups; the tick loop wants its thread woken on time (measured: lateness p50
    down by about 50 µs). Per thread: called by the thread that runs the loop."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(29, ctypes.c_ulong(1), ctypes.c_ulong(0), ctypes.c_ulong(0), ctypes.c_ulong(0))


def _request_rt(log: TextIO, prog: str) -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(_RT_PRIORITY))
        print(f"{prog}: --rt: SCHED_FIFO priority {_RT_PRIORITY}", file=log)
    except OSError as exc:
        print(
            f"{prog}: --rt: SCHED_FIFO priority {_RT_PRIORITY} refused ({exc.strerror}): needs "
            "root, CAP_SYS_NICE or an rtprio limit; running with normal scheduling",
            file=log,
        )
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(1 | 2) != 0:  # MCL_CURRENT | MCL_FUTURE
        reason = os.strerror(ctypes.get_errno())
        print(f"{prog}: --rt: mlockall refused ({reason}); memory may be paged", file=log)
    else:
        print(f"{prog}: --rt: memory locked (mlockall)", file=log)


def _error_code(exc: BaseException) -> int | None:
    code = getattr(exc, "error_code", None)
    if isinstance(code, int):
        return code
    cause = exc.__cause__ or exc.__context__
    return cause.errno if isinstance(cause, OSError) else None


def _send(bus: can.BusABC, msg: can.Message, give_up: float) -> str | None:
    """Send, retrying a full queue until ``give_up``; None when sent, else the reason."""
    while True:
        try:
            bus.send(msg, timeout=0.0)
            return None
        except can.CanError as exc:
            code = _error_code(exc)
            if code in _GONE:
                raise InterfaceGoneError(str(exc)) from exc
            if code in (errno.ENETDOWN,) or time.monotonic() >= give_up:
                return str(exc)
            time.sleep(50e-6)


def _print_events(node: _core.PlantNode, opts: HostOptions, log: TextIO) -> None:
    for t, warning, text in node.take_events():
        if opts.json:
            print_json_record({"type": "event", "time": t, "warning": warning, "text": text}, log)
        else:
            print(f"{opts.prog}: [t={t:.3f} s] {'warning: ' if warning else ''}{text}", file=log)


def _report(node: _core.PlantNode, opts: HostOptions, log: TextIO) -> None:
    s: dict[str, Any] = node.stats()
    if opts.json:
        print_json_record({"type": "report", "time": node.time, **s}, log)
        return
    print(
        f"{opts.prog}: t={node.time:.3f} s ticks={s['ticks']} overruns={s['overruns']} "
        f"sent={s['frames_sent']} send_errors={s['send_errors']} rx={s['rx_frames']} "
        f"ignored={s['rx_ignored']} late_p99={s['window_late']['p99_us']:.0f} us "
        f"work_p99={s['window_work']['p99_us']:.0f} us",
        file=log,
    )


def serve(
    bus: can.BusABC,
    node: _core.PlantNode,
    opts: HostOptions,
    stop: threading.Event | None = None,
    log: TextIO | None = None,
) -> int:
    """Run the node on ``bus`` until ``opts.duration`` of plant time or ``stop`` is set.

    Returns 0, or 1 when the interface disappeared. Events and reports go to ``log``
    (default stderr).
    """
    out = log if log is not None else sys.stderr
    stop = stop if stop is not None else threading.Event()
    paced = opts.time_scale > 0
    dt = node.tick_s / opts.time_scale if paced else 0.0
    max_ticks = round(opts.duration / node.tick_s) if opts.duration is not None else None
    _print_events(node, opts, out)
    if paced:
        _tight_timer_slack()  # PR_SET_TIMERSLACK (29): 1 ns
    t0 = time.monotonic()
    next_report = t0 + opts.report
    behind_reported = False
    k = 1
    while not stop.is_set() and (max_ticks is None or k <= max_ticks):
        due = t0 + k * dt
        next_due = t0 + (k + 1) * dt
        if paced:
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        wake = time.monotonic()
        late = wake - due if paced else 0.0
        if late > 1.0 and not behind_reported:
            print(
                f"{opts.prog}: warning: more than 1 s behind the schedule; this machine cannot "
                f"run the plant at time scale {opts.time_scale:g} (try a smaller --time-scale)",
                file=out,
            )
            behind_reported = True
        for _ in range(_MAX_RX_PER_TICK):
            try:
                msg = bus.recv(timeout=0.0)
            except can.CanError as exc:
                if _error_code(exc) in _GONE:
                    print(f"{opts.prog}: error: the interface disappeared: {exc}", file=out)
                    return 1
                raise
            if msg is None:
                break
            if msg.is_error_frame:
                continue
            data = b"" if msg.is_remote_frame else bytes(msg.data)
            node.handle_frame(msg.arbitration_id, msg.is_extended_id, data)
        give_up = next_due if paced else time.monotonic() + 1e-3
        for ident, ext, data in node.tick():
            frame = can.Message(arbitration_id=ident, is_extended_id=ext, data=data, is_fd=opts.fd)
            try:
                reason = _send(bus, frame, give_up)
            except InterfaceGoneError as exc:
                node.record_send(ident, ext, False)
                print(f"{opts.prog}: error: the interface disappeared: {exc}", file=out)
                return 1
            node.record_send(ident, ext, reason is None)
        done = time.monotonic()
        node.record_timing(done - wake, late, paced and done > next_due)
        _print_events(node, opts, out)
        if opts.report > 0 and done >= next_report:
            _report(node, opts, out)
            next_report += opts.report
        k += 1
    return 0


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
        sc, allow_fault_injection=args.allow_fault_injection, stop_on_alarm=args.stop_on_alarm
    )
    opts = HostOptions(args.time_scale, args.duration, args.fd, args.report, args.json)
    bus = open_bus(args.interface, args.channel, fd=args.fd)
    stop = threading.Event()

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    if args.rt:
        _request_rt(sys.stderr, opts.prog)
    print(
        f"{opts.prog}: {args.interface} {args.channel} "
        f"({'CAN FD frames' if args.fd else 'classical CAN'}), scenario {sc.name}, "
        f"tick {1e3 * node.tick_s:g} ms, time scale {args.time_scale:g}, fault injection "
        f"{'allowed' if args.allow_fault_injection else 'off'}, stop on alarm "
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
        print(json.dumps(record | {"drive_state": node.state} | stats))
    else:
        print(f"{opts.prog}: {how} after {wall:.3f} s wall clock\n{node.summary()}", end="")
    return status
