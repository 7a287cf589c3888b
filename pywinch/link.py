"""A service's hold on a bus that fails and comes back: retry, reopen, one line per change.

:class:`BusLink` wraps the python-can bus a long-running service (``pywinch diagnose``,
``monitor``, ``record``) reads and writes. Its ``recv`` and ``send`` never raise for bus
trouble; they note it:

- **receive failed** (the interface went down: ENETDOWN; it was deleted: ENODEV; any other
  error of the socket): the link is *out*; it retries with a backoff (10 ms doubling to
  1 s) and, unless the interface is only down (ENETDOWN: the same socket hears it when it
  is up again), closes the bus and reopens it (``reopen``) with the same backoff; also
  after :data:`REOPEN_AFTER_S` out without a frame. It is back
  with the first frame received.
- **bus-off**: an error frame of the controller (class ``CAN_ERR_BUSOFF``) puts the link
  out until a data frame (or a ``CAN_ERR_RESTARTED``) arrives.
- **transmit failed** (ENOBUFS, the transmit queue full as on an unacknowledged bus;
  ENETDOWN): the frame is not sent (a late heartbeat is worth nothing), counted; the link
  is *degraded* until a send succeeds. Every frame due is the next try.
- **receive-queue drops** (the kernel's SO_RXQ_OVFL count, :func:`pywinch.bus.rx_dropped`):
  counted; the link is degraded until :data:`DROPS_QUIET_S` pass without a new drop.

Each change of condition is reported once (``report``, one line), never per retry. The gap
of an outage — from the last data frame before it to the first after it — is handed to the
caller once (:meth:`take_gap`): the diagnosis treats its samples as lost.
"""

from __future__ import annotations

import contextlib
import errno
import time
from collections.abc import Callable
from dataclasses import dataclass

import can

from pywinch.bus import enlarge_receive_buffer, open_bus, rx_dropped
from pywinch.errors import Error

__all__ = [
    "DROPS_QUIET_S",
    "REOPEN_AFTER_S",
    "BusLink",
    "Gap",
    "LinkStats",
    "describe",
    "open_link",
]

#: Out this long (wall seconds) without a frame, the bus is closed and reopened: an interface
#: deleted and created again has a new index, an old socket never hears it.
REOPEN_AFTER_S = 3.0
#: A receive queue that dropped frames counts as degraded until this long without a new drop.
DROPS_QUIET_S = 1.0
_BACKOFF_START_S = 0.01
_BACKOFF_MAX_S = 1.0
_CAN_ERR_BUSOFF = 0x40  # error class bits of an error frame's identifier (linux/can/error.h)
_CAN_ERR_RESTARTED = 0x100


@dataclass(frozen=True)
class Gap:
    """Frames missed between two data frames: an outage, or the receive queue's drops."""

    start: float  # timestamp of the last data frame before
    end: float  # timestamp of the first data frame after
    dropped: int = 0  # frames the kernel dropped in it (0: unknown, an outage)


@dataclass
class LinkStats:
    """What the link lived through (for the summary line, the JSON and the status)."""

    outages: int = 0  # times receiving stopped (interface down, deleted, bus-off…)
    outage_s: float = 0.0  # wall seconds out, outages ended so far
    reopened: int = 0  # times the bus was closed and opened again
    receive_errors: int = 0  # failed receive calls (the retries included)
    send_failed: int = 0  # frames not sent (ENOBUFS, interface down)
    rx_dropped: int = 0  # frames the kernel dropped from the receive queue (SO_RXQ_OVFL)
    error_frames: int = 0  # error frames received
    bus_off: int = 0  # bus-off error frames received


def _why(exc: BaseException) -> str:
    code = getattr(exc, "error_code", None) or getattr(exc, "errno", None)
    name = errno.errorcode.get(code, "") if isinstance(code, int) else ""
    text = str(exc).split(" [Error Code")[0]
    return f"{text} ({name})" if name and name not in text else text


def _errno(exc: BaseException) -> int | None:
    code = getattr(exc, "error_code", None) or getattr(exc, "errno", None)
    return code if isinstance(code, int) else None


class BusLink:
    """A bus that may fail and come back; ``recv``/``send`` never raise for bus trouble."""

    def __init__(
        self,
        bus: can.BusABC,
        *,
        reopen: Callable[[], can.BusABC] | None = None,
        report: Callable[[str], None] | None = None,
    ) -> None:
        """``reopen``: opens the bus again (the same channel and options), raising a
        :class:`pywinch.Error` or ``OSError`` while it cannot; without it a vanished device
        is retried on the old socket only. ``report``: gets one line per change."""
        self.bus: can.BusABC | None = bus
        self.reopen = reopen
        self.report = report or (lambda line: None)
        self.stats = LinkStats()
        self.rx_trouble: str | None = None  # why nothing can be received now
        self.tx_trouble: str | None = None  # why frames cannot be sent now
        self.last_rx: float | None = None  # timestamp of the last data frame received
        self._out_since: float | None = None  # wall clock: when receiving stopped
        self._gap_from: float | None = None  # the last data frame's timestamp then
        self._gap: Gap | None = None  # an ended outage not yet taken
        self._quiet_since: float | None = None  # wall clock: out and silent since (reopen)
        self._backoff = _BACKOFF_START_S
        self._need_reopen = False
        self._reopen_failing = False
        self._drops_seen = 0
        self._drops_at = -float("inf")
        self._unsent_since_ok = 0

    # ---- state -------------------------------------------------------------------------
    @property
    def trouble(self) -> str | None:
        """What is wrong with the bus now (``None``: nothing): receiving, sending or drops."""
        if self.rx_trouble is not None:
            return self.rx_trouble
        if self.tx_trouble is not None:
            return self.tx_trouble
        if time.monotonic() - self._drops_at < DROPS_QUIET_S:
            return "receive queue overflowing"
        return None

    def take_gap(self) -> Gap | None:
        """Frames missed just before the frame ``recv`` returned last, once: an outage that
        ended with it, a silence while transmitting failed, or frames the receive queue
        dropped; ``None`` if nothing was missed."""
        gap, self._gap = self._gap, None
        return gap

    def _go_out(self, why: str) -> None:
        if self.rx_trouble is None:
            self.stats.outages += 1
            self._out_since = self._quiet_since = time.monotonic()
            self._gap_from = self.last_rx
            self.report(f"bus lost: {why}; retrying")
        self.rx_trouble = why

    def _come_back(self, msg: can.Message) -> None:
        assert self._out_since is not None
        out_s = time.monotonic() - self._out_since
        self.stats.outage_s += out_s
        if self._gap_from is not None:
            self._gap = Gap(self._gap_from, msg.timestamp)
        self.report(f"bus back after {out_s:.1f} s ({self.rx_trouble})")
        self.rx_trouble = None
        self._out_since = self._quiet_since = None
        self._backoff = _BACKOFF_START_S
        self._need_reopen = False

    # ---- receiving ---------------------------------------------------------------------
    def recv(self, timeout: float) -> can.Message | None:
        """The next frame, or ``None`` after ``timeout`` (or after a failure and its backoff)."""
        if self.rx_trouble is not None and (
            self._need_reopen
            or (
                self._quiet_since is not None
                and time.monotonic() - self._quiet_since > REOPEN_AFTER_S
            )
        ):
            self._try_reopen()
        if self.bus is None:
            self._sleep()
            return None
        try:
            msg = self.bus.recv(timeout=timeout)
        except (can.CanError, OSError, ValueError) as exc:  # ValueError: a closed socket
            self.stats.receive_errors += 1
            if _errno(exc) != errno.ENETDOWN:  # down: the same socket hears it come back up
                self._need_reopen = True
            self._go_out(f"receive failed: {_why(exc)}")
            self._sleep()
            return None
        new_drops = self._note_drops()
        if msg is None:
            return None
        if msg.is_error_frame:
            self._error_frame(msg)
            return msg
        before, self.last_rx = self.last_rx, msg.timestamp
        if self.rx_trouble is not None:
            self._come_back(msg)
        elif before is not None and (new_drops or self.tx_trouble is not None):
            # frames the queue dropped lie between the last frame read and this one; while
            # transmitting fails, the bus may be silent (nobody acknowledges) without a
            # receive error: the caller decides whether the gap is longer than a tick
            self._gap = Gap(before, msg.timestamp, new_drops)
        return msg

    def _error_frame(self, msg: can.Message) -> None:
        self.stats.error_frames += 1
        if msg.arbitration_id & _CAN_ERR_BUSOFF:
            self.stats.bus_off += 1
            self._go_out("bus-off (error frame)")
        elif msg.arbitration_id & _CAN_ERR_RESTARTED and self.rx_trouble is not None:
            self._come_back(msg)

    def _note_drops(self) -> int:
        assert self.bus is not None
        dropped = rx_dropped(self.bus)
        if dropped is None or dropped == self._drops_seen:
            return 0
        new = dropped - self._drops_seen if dropped > self._drops_seen else dropped
        self._drops_seen = dropped
        if time.monotonic() - self._drops_at >= DROPS_QUIET_S:
            self.report(f"receive queue overflowed: frames dropped by the kernel (+{new})")
        self.stats.rx_dropped += new
        self._drops_at = time.monotonic()
        return new

    def _sleep(self) -> None:
        time.sleep(self._backoff)
        self._backoff = min(2.0 * self._backoff, _BACKOFF_MAX_S)

    def _try_reopen(self) -> None:
        if self.reopen is None:
            self._need_reopen = False
            return
        if self.bus is not None:
            self._close()
        try:
            self.bus = self.reopen()
        except (Error, OSError, can.CanError) as exc:
            if not self._reopen_failing:
                self.report(f"cannot reopen the bus yet: {exc}; retrying")
                self._reopen_failing = True
            return
        self.stats.reopened += 1
        self._drops_seen = 0
        self._need_reopen = False
        self._quiet_since = time.monotonic()  # the next reopen only if this one stays silent
        if self._reopen_failing:
            self.report("bus reopened")
        self._reopen_failing = False

    # ---- sending -----------------------------------------------------------------------
    def send(self, msg: can.Message) -> bool:
        """Send ``msg``; ``False`` if it could not be (counted; the next frame is the retry)."""
        if self.bus is None:
            self.stats.send_failed += 1
            return False
        try:
            self.bus.send(msg)
        except (can.CanError, OSError, ValueError) as exc:
            self.stats.send_failed += 1
            self._unsent_since_ok += 1
            if self.tx_trouble is None:
                self.tx_trouble = f"transmit failed: {_why(exc)}"
                self.report(f"{self.tx_trouble}; frames not sent are counted, retrying")
            return False
        if self.tx_trouble is not None:
            self.report(f"transmit works again ({self._unsent_since_ok} frames not sent)")
            self.tx_trouble = None
            self._unsent_since_ok = 0
        return True

    def _close(self) -> None:
        assert self.bus is not None
        with contextlib.suppress(can.CanError, OSError, ValueError):
            self.bus.shutdown()
        self.bus = None

    def shutdown(self) -> None:
        """Close the bus (if open)."""
        if self.bus is not None:
            self._close()


def open_link(
    interface: str,
    channel: str | int,
    *,
    report: Callable[[str], None] | None = None,
    **config: object,
) -> BusLink:
    """Open a service's bus (:func:`pywinch.bus.open_bus`, raising its ``BusError``) with a
    large receive queue on SocketCAN, as a :class:`BusLink` that reopens it the same way."""

    def opened() -> can.BusABC:
        bus = open_bus(interface, channel, **config)
        enlarge_receive_buffer(bus)
        return bus

    return BusLink(opened(), reopen=opened, report=report)


def describe(stats: LinkStats) -> str:
    """The bus's troubles in one phrase for a summary line ('' if there were none)."""
    parts = []
    if stats.outages:
        parts.append(f"{stats.outages} outage(s), {stats.outage_s:.1f} s")
    if stats.reopened:
        parts.append(f"reopened {stats.reopened}x")
    if stats.bus_off:
        parts.append(f"{stats.bus_off} bus-off")
    if stats.send_failed:
        parts.append(f"{stats.send_failed} frames not sent")
    if stats.rx_dropped:
        parts.append(f"{stats.rx_dropped} frames dropped by the receive queue")
    return "; ".join(parts)
