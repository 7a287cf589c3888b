"""python-can's SocketCAN bus, plus the receive-queue drops the kernel reports (SO_RXQ_OVFL).

When a socket's receive queue is full, the kernel drops the frame and counts it in the
socket's drop counter; with the socket option ``SO_RXQ_OVFL`` set, every frame received
after a drop carries that counter (cumulative, 32 bits) as ancillary data. python-can 4.6's
``SocketcanBus`` cannot give it: its ``capture_message`` asks for room for one control
message (the timestamp) and asserts that exactly one came. This subclass enables the option
and reads both control messages; everything else (opening, filters, sending, shutdown) is
python-can's, and it stays a :class:`can.BusABC`.
"""

from __future__ import annotations

import select
import socket
import struct

import can
from can.interfaces.socketcan import constants
from can.interfaces.socketcan.socketcan import SocketcanBus, dissect_can_frame

__all__ = ["SO_RXQ_OVFL", "DropCountingSocketcanBus"]

#: Linux's socket option (include/uapi/asm-generic/socket.h); not in Python's socket module.
SO_RXQ_OVFL = 40
_TIMESPEC = struct.Struct("@ll")
_DROPS = struct.Struct("=I")
_ANCILLARY = socket.CMSG_SPACE(_TIMESPEC.size) + socket.CMSG_SPACE(_DROPS.size)


class DropCountingSocketcanBus(SocketcanBus):
    """A SocketCAN bus whose :attr:`rx_dropped` counts the frames the kernel dropped from its
    receive queue (since it was opened)."""

    def __init__(self, channel: str = "", **kwargs: object) -> None:
        """As :class:`can.interfaces.socketcan.SocketcanBus` (``receive_own_messages``,
        ``fd``, ``can_filters``…)."""
        super().__init__(channel=channel, **kwargs)  # type: ignore[arg-type]
        self.rx_dropped = 0
        self._drops_raw = 0
        self.socket.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            ready, _, _ = select.select([self.socket], [], [], timeout)
        except OSError as error:  # e.g. the interface went down
            raise can.CanOperationError(
                f"Failed to receive: {error.strerror}", error.errno
            ) from error
        if not ready:
            return None, self._is_filtered
        return self._capture(), self._is_filtered

    def _capture(self) -> can.Message:
        try:
            cf, ancillary, msg_flags, _ = self.socket.recvmsg(constants.CANFD_MTU, _ANCILLARY)
        except OSError as error:
            raise can.CanOperationError(
                f"Error receiving: {error.strerror}", error.errno
            ) from error
        timestamp = 0.0
        for level, kind, data in ancillary:
            if level != socket.SOL_SOCKET:
                continue
            if kind == constants.SO_TIMESTAMPNS:
                seconds, nanoseconds = _TIMESPEC.unpack_from(data)
                timestamp = seconds + nanoseconds * 1e-9
            elif kind == SO_RXQ_OVFL:
                (raw,) = _DROPS.unpack_from(data)
                self.rx_dropped += (raw - self._drops_raw) % (1 << 32)
                self._drops_raw = raw
        can_id, dlc, flags, data = dissect_can_frame(cf)
        is_extended = bool(can_id & constants.CAN_EFF_FLAG)
        return can.Message(
            timestamp=timestamp,
            channel=self.channel,
            arbitration_id=can_id & (0x1FFFFFFF if is_extended else 0x7FF),
            is_extended_id=is_extended,
            is_remote_frame=bool(can_id & constants.CAN_RTR_FLAG),
            is_error_frame=bool(can_id & constants.CAN_ERR_FLAG),
            is_fd=len(cf) == constants.CANFD_MTU,
            is_rx=not bool(msg_flags & socket.MSG_DONTROUTE),
            bitrate_switch=bool(flags & constants.CANFD_BRS),
            error_state_indicator=bool(flags & constants.CANFD_ESI),
            dlc=dlc,
            data=data,
        )
