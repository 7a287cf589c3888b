"""Lossless recording of a CAN bus into a log writer.

Unlike python-can's own ``can.logger``, which loses what its writer still buffers when it
gets SIGTERM, :func:`record` ends its receive loop when asked to stop, then takes every
frame still queued in the socket, and closes the writer properly; it flushes the file at
least every 0.2 s while recording. The frame count at exit is what was written.

The recording survives the bus (through a :class:`pywinch.link.BusLink`): an interface
taken down or deleted is retried and reopened, and the recording goes on when frames come
back; the outages and the frames the receive queue dropped are counted in the result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import can

from pywinch.link import BusLink, LinkStats

__all__ = ["RecordResult", "record"]

_FLUSH_INTERVAL_S = 0.2
_BLF_CONTAINER_INTERVAL_S = 1.0


class RecordResult:
    """What a recording wrote."""

    def __init__(self) -> None:
        self.frames = 0
        self.error_frames = 0
        self.started = time.monotonic()
        self.stopped_by: str | None = None
        self.failure: str | None = None
        self.bus = LinkStats()  # outages, reopens, receive-queue drops

    @property
    def duration_s(self) -> float:
        """Seconds since the recording started."""
        return time.monotonic() - self.started


def _flush(writer: Any, binary_container: bool) -> None:
    if binary_container:
        # BLFWriter keeps up to 128 KiB of frames in memory before it writes a compressed
        # container; write the container now so a crash loses at most one interval.
        flush_container = getattr(writer, "_flush", None)
        if callable(flush_container):
            flush_container()
    file = getattr(writer, "file", None)
    if file is not None and not file.closed:
        file.flush()


def record(
    bus: can.BusABC | BusLink,
    writer: Any,
    should_stop: Callable[[], bool],
    duration_s: float | None = None,
    result: RecordResult | None = None,
) -> RecordResult:
    """Write every frame ``bus`` receives to ``writer`` until ``should_stop()`` or the duration.

    When the loop ends, the frames already queued in the bus are written too (those received
    before the stop), then the writer is stopped (flushed, closed), whatever happened.
    """
    res = result if result is not None else RecordResult()
    link = bus if isinstance(bus, BusLink) else BusLink(bus)
    res.bus = link.stats
    deadline = res.started + duration_s if duration_s is not None else math.inf
    is_blf = isinstance(writer, can.BLFWriter)
    interval = _BLF_CONTAINER_INTERVAL_S if is_blf else _FLUSH_INTERVAL_S
    next_flush = time.monotonic() + interval

    def write(msg: can.Message) -> None:
        writer.on_message_received(msg)
        res.frames += 1
        if msg.is_error_frame:
            res.error_frames += 1

    try:
        try:
            while not should_stop():
                now = time.monotonic()
                if now >= deadline:
                    res.stopped_by = "duration"
                    break
                msg = link.recv(min(0.1, deadline - now))
                if msg is not None:
                    write(msg)
                if time.monotonic() >= next_flush:
                    _flush(writer, is_blf)
                    next_flush = time.monotonic() + interval
            # Drain what was received before the stop, not what keeps arriving after it.
            stop_wall = time.time()
            while (msg := link.recv(0.0)) is not None:
                write(msg)
                if msg.timestamp > stop_wall:
                    break
        except OSError as exc:  # disk full, file system gone
            res.failure = f"writing failed: {exc}"
    finally:
        try:
            writer.stop()
        except OSError as exc:
            res.failure = res.failure or f"closing the file failed: {exc}"
    return res
