"""The live diagnosis: frames from a python-can bus through a session, gateway frames back.

:func:`run_live` is THE receive loop: ``pywinch diagnose`` runs it as it is, ``pywinch
monitor`` (:func:`pywinch.monitor_view.watch`) and ``pywinch demo`` (:mod:`pywinch.demo`)
with their hooks. One frame at a time, as it arrives: the frame is pushed (if
:func:`usable`), the samples it completes are run, the alarm events reported, the gateway
frames due sent (unless listen-only). When nothing usable arrived for a moment, the
session's clock runs on (:meth:`~pywinch.diagnosis.session.DiagnosisSession.idle`), so a
silent sensor counts as lost.

The loop survives the bus: it reads and writes through a :class:`pywinch.link.BusLink`
(interface down, deleted, bus-off, ENOBUFS, receive-queue drops: retried, reopened,
reported once per change). While the bus is in trouble, GW_Status says ``degraded``
(:meth:`~pywinch.diagnosis.session.DiagnosisSession.bus_condition`); the gap of an outage
or of dropped frames is handed to the session
(:meth:`~pywinch.diagnosis.session.DiagnosisSession.bus_gap`) before the frame after it:
its samples are LOST, the diagnosis restarts after it, and it is never a fault.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable

import can

from pywinch.diagnosis.alarms import AlarmEvent
from pywinch.diagnosis.session import DiagnosisSession
from pywinch.link import BusLink

__all__ = ["RECV_TIMEOUT_S", "run_live", "settle_heap", "usable"]

#: The longest the loop waits for a frame before it runs the clock on and checks its
#: stop conditions and periodic hook.
RECV_TIMEOUT_S = 0.01


def usable(msg: can.Message) -> bool:
    """The live diagnosis's one frame filter: a classical data frame with an 11-bit
    identifier is pushed into the session; error frames (bus state, no data), remote
    requests (no data) and extended-identifier frames (none in the winch's contract) are
    not."""
    return not (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id)


def settle_heap() -> None:
    """Collect once and freeze what start-up built, before the bus is opened.

    Call it before opening the bus: a frame queued in the socket while the collection runs
    waits for it (or is dropped when the queue is small); :func:`run_live` calls it only if
    nothing is frozen yet.

    The modules, the DBC, the design and the filters are some 80,000 long-lived objects; a
    full garbage collection walks all of them (10-25 ms measured), which a 2 ms deadline
    cannot absorb. Frozen, they are never walked again; what the loop allocates is young
    and short-lived and is collected as before.
    """
    gc.collect()
    gc.freeze()


def run_live(
    session: DiagnosisSession,
    bus: can.BusABC | BusLink,
    *,
    listen_only: bool,
    duration: float | None = None,
    on_event: Callable[[AlarmEvent], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_frame: Callable[[can.Message], None] | None = None,
    on_period: Callable[[], None] | None = None,
    period: float = 1.0,
) -> int:
    """Receive from ``bus`` until ``should_stop()`` or ``duration`` wall seconds; returns
    the number of frames pushed into the session.

    Hooks: ``on_frame`` gets every frame received, before the filter (bus statistics);
    ``on_event`` every alarm event as it happens; ``on_period`` is called every ``period``
    wall-clock seconds (the first after one period), after the frame at hand is handled.
    ``listen_only``: the gateway frames are made (the session's state is the same) but
    never sent. ``bus``: a python-can bus, or a :class:`~pywinch.link.BusLink` that can
    reopen it and reports the bus's changes (a bare bus is wrapped in one that cannot).
    """
    if gc.get_freeze_count() == 0:
        settle_heap()
    link = bus if isinstance(bus, BusLink) else BusLink(bus)
    n = 0
    started = time.monotonic()
    t_end = None if duration is None else started + duration
    next_period = math.inf if on_period is None else started + period
    while True:
        if should_stop is not None and should_stop():
            break
        if t_end is not None and time.monotonic() >= t_end:
            break
        msg = link.recv(RECV_TIMEOUT_S)
        trouble = link.trouble
        if trouble != session.diag.bus_trouble:
            session.bus_condition(trouble)
        if msg is None:
            now = time.time()
            session.idle()
        else:
            now = msg.timestamp
            if on_frame is not None:
                on_frame(msg)
            if usable(msg):
                gap = link.take_gap()
                if gap is not None:
                    for ev in session.bus_gap(gap.start, gap.end, gap.dropped):
                        if on_event is not None:
                            on_event(ev)
                n += 1
                for ev in session.push(msg.timestamp, msg.arbitration_id, bytes(msg.data)):
                    if on_event is not None:
                        on_event(ev)
            else:
                session.idle()
        _, events = session.step()
        if on_event is not None:
            for ev in events:
                on_event(ev)
        for frame in session.due(max(now, session.now)):
            if not listen_only:
                link.send(
                    can.Message(
                        arbitration_id=frame.frame_id, data=frame.data, is_extended_id=False
                    )
                )
        if on_period is not None:
            wall = time.monotonic()
            if wall >= next_period:
                on_period()
                next_period += period
                if next_period <= wall:  # a slow hook: skip the missed periods
                    next_period = wall + period
    return n
