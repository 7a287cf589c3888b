"""The Python host of the virtual winch's node: python-can in and out, and the pacing.

The node (what is sent when, what received frames do, the statistics) is the C++ core that
``winch-plant`` runs too (``_core.PlantNode``, cpp/sim/hil_node.hpp), so both put the same
frames on the bus and act the same way; this module is the host. Tick k is due at
t0 + k·tick/time_scale on ``time.monotonic``; the loop sleeps to that absolute deadline, so a
late tick does not shift the later ones. Each tick: read every frame waiting (at most 512),
step the plant, send the frames due (a full transmit queue is retried until the next tick is
due), account the work time, wake-up lateness and overruns.
"""

from __future__ import annotations

import ctypes
import errno
import math
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import can
import numpy as np

from pywinch import _core
from pywinch.errors import Error, UsageError
from pywinch.jsonl import print_json_record
from pywinch.logs.arrays import FrameArrays
from pywinch.logs.writer import LOG_FORMATS, open_writer
from pywinch.plant import (
    PlantError,
    Scenario,
    load_params,
    load_scenario,
)

__all__ = [
    "SIMULATE_FORMATS",
    "HostOptions",
    "InterfaceGoneError",
    "build_node",
    "load_run_scenario",
    "node_frame_arrays",
    "request_rt",
    "serve",
    "simulate_to_log",
    "tight_timer_slack",
]

#: The log formats ``simulate_to_log`` writes, by suffix (those of pywinch.logs.writer).
SIMULATE_FORMATS = LOG_FORMATS
_CHUNK_TICKS = 2000
_MAX_RX_PER_TICK = 512
_RT_PRIORITY = 80
_GONE = {errno.ENODEV, errno.ENXIO}


class InterfaceGoneError(Error):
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
        raise UsageError(str(exc)) from exc
    return sc


def build_node(
    sc: Scenario,
    *,
    allow_fault_injection: bool = False,
    stop_on_alarm: bool = False,
    allow_commands: bool = False,
) -> _core.PlantNode:
    """The C++ node for a scenario; a :class:`~pywinch.errors.UsageError` for what the core
    rejects. HIL_FaultInject frames are acted on only with ``allow_fault_injection``,
    HIL_Command frames only with ``allow_commands`` (otherwise both are counted and
    ignored)."""
    try:
        faults = [e.spec() for e in sc.faults]
        return _core.PlantNode(
            dict(sc.params),
            sc.seed,
            sc.noise,
            dict(sc.profile),
            faults,
            allow_fault_injection,
            stop_on_alarm,
            allow_commands,
        )
    except ValueError as exc:
        raise UsageError(f"scenario {sc.name}: {exc}") from exc


def node_frame_arrays(node: _core.PlantNode, ticks: int, fault_frames: bool = False) -> FrameArrays:
    """The frames of ``ticks`` unpaced ticks of ``node`` as arrays (classical frames only,
    payloads little-endian in a uint64): what ``pywinch simulate`` and the array reader
    give, for in-memory runs that need no log file (campaigns, calibration tools)."""
    out = node.run_unpaced(ticks, fault_frames)
    keep = ~np.asarray(out["is_extended"], dtype=bool)
    data = np.ascontiguousarray(out["data"])[keep].astype(np.uint64)
    payload = np.zeros(len(data), dtype=np.uint64)
    for k in range(data.shape[1] if data.ndim == 2 else 0):
        payload |= data[:, k] << np.uint64(8 * k)
    return FrameArrays(
        np.asarray(out["time"], dtype=np.float64)[keep],
        np.asarray(out["id"], dtype=np.int64)[keep],
        np.asarray(out["len"], dtype=np.int64)[keep],
        payload,
    )


def tight_timer_slack() -> None:
    """The kernel may defer a normal thread's timer by up to its slack (50 µs by default)
    to batch wake-ups; the tick loop wants its thread woken on time (measured: lateness p50
    down by about 50 µs). Per thread: called by the thread that runs the loop."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(29, ctypes.c_ulong(1), ctypes.c_ulong(0), ctypes.c_ulong(0), ctypes.c_ulong(0))


def request_rt(log: TextIO, prog: str) -> None:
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
        tight_timer_slack()  # PR_SET_TIMERSLACK (29): 1 ns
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


def simulate_to_log(
    scenario: str,
    output: Path,
    *,
    duration: float | None = None,
    params_file: str | None = None,
    channel: str = "vcan0",
    fault_frames: bool = True,
) -> dict[str, Any]:
    """Simulate ``scenario`` into ``output``; returns the summary record."""
    suffix = output.suffix.lower()
    if suffix not in SIMULATE_FORMATS:
        known = ", ".join(f"{s} ({n})" for s, n in SIMULATE_FORMATS.items())
        raise UsageError(f"{output}: unknown log format '{suffix}' (one of {known})")
    sc = load_run_scenario(scenario, params_file)
    total = duration if duration is not None else sc.duration
    if not (math.isfinite(total) and total > 0):
        raise UsageError(f"--duration must be a finite number > 0 s, not {total}")
    node = build_node(sc)
    n_ticks = round(total / node.tick_s)
    per_id: dict[int, int] = {}
    written = 0
    t_wall = time.monotonic()
    try:
        writer = open_writer(output, channel)
    except OSError as exc:
        raise UsageError(f"{output}: cannot write: {exc.strerror}") from exc
    try:
        done = 0
        while done < n_ticks:
            chunk = min(_CHUNK_TICKS, n_ticks - done)
            frames = node.run_unpaced(chunk, fault_frames)
            done += chunk
            times = frames["time"].tolist()
            ids = frames["id"].tolist()
            ext = frames["is_extended"].tolist()
            lens = frames["len"].tolist()
            data = np.ascontiguousarray(frames["data"])
            for k, ident in enumerate(ids):
                writer.on_message_received(
                    can.Message(
                        timestamp=times[k],
                        arbitration_id=ident,
                        is_extended_id=ext[k],
                        data=data[k, : lens[k]].tobytes(),
                        is_rx=False,
                    )
                )
                per_id[ident] = per_id.get(ident, 0) + 1
            written += len(ids)
    finally:
        writer.stop()
    wall = time.monotonic() - t_wall
    stats: dict[str, Any] = node.stats()
    return {
        "type": "summary",
        "scenario": sc.name,
        "output": str(output),
        "format": SIMULATE_FORMATS[suffix],
        "plant_time": node.time,
        "wall_s": wall,
        "speed_vs_real_time": node.time / wall if wall > 0 else None,
        "frames": written,
        "frames_per_id": {f"0x{i:03X}": n for i, n in sorted(per_id.items())},
        "fault_frames": per_id.get(0x400, 0),
        "work_us": stats["work"],
    }
