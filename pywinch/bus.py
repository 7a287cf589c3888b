"""Bus access: every transport is a python-can ``BusABC``; frames are decoded with the DBC.

On SocketCAN, :func:`open_bus` opens :class:`~pywinch.socketcan.DropCountingSocketcanBus`
(python-can's bus, plus the receive-queue drops the kernel reports) and
:func:`enlarge_receive_buffer` gives its socket a large receive queue. :class:`BusLink`
(pywinch.link) keeps a service on a bus that fails and comes back.
"""

from __future__ import annotations

import errno
import socket
from dataclasses import dataclass
from typing import Any

import can
from cantools.database.can import Database, Message

from pywinch.errors import Error

__all__ = [
    "RECEIVE_BUFFER_BYTES",
    "BusError",
    "DecodedFrame",
    "decode_frame",
    "encode_frame",
    "enlarge_receive_buffer",
    "open_bus",
    "rx_dropped",
]

#: The receive queue :func:`enlarge_receive_buffer` asks for.
RECEIVE_BUFFER_BYTES = 8 << 20
_SO_RCVBUFFORCE = 33  # Linux; lets root exceed net.core.rmem_max


class BusError(Error):
    """A bus could not be opened or used; the message says which and why."""


def open_bus(interface: str, channel: str | int, **config: Any) -> can.BusABC:
    """Open a python-can bus, turning the many ways this fails into one clear :class:`BusError`.

    ``config`` is passed to :class:`can.Bus` (``receive_own_messages``, ``fd``, ``bitrate``…).
    """
    try:
        if interface == "socketcan":
            from pywinch.socketcan import DropCountingSocketcanBus

            return DropCountingSocketcanBus(channel=str(channel), **config)
        return can.Bus(interface=interface, channel=channel, **config)
    except can.CanInterfaceNotImplementedError as exc:
        raise BusError(f"interface '{interface}' is not available here: {exc}") from exc
    except OSError as exc:
        if exc.errno == errno.EAFNOSUPPORT:
            raise BusError(
                f"cannot open {interface} channel '{channel}': this kernel has no SocketCAN "
                "support (use tools/vcan-vm, or another python-can interface such as virtual)"
            ) from exc
        if exc.errno == errno.ENODEV:
            raise BusError(f"cannot open {interface} channel '{channel}': no such device") from exc
        raise BusError(f"cannot open {interface} channel '{channel}': {exc}") from exc
    except (can.CanError, ValueError, TypeError) as exc:
        raise BusError(f"cannot open {interface} channel '{channel}': {exc}") from exc


def enlarge_receive_buffer(bus: can.BusABC, size: int = RECEIVE_BUFFER_BYTES) -> int | None:
    """Give a SocketCAN bus's socket a large receive queue; the size granted, or ``None``
    (not a socket bus: python-can's virtual bus, udp_multicast…).

    The default queue (about 200 KB, a few hundred frames) fills in tens of milliseconds on a
    busy 1 Mbit/s bus whenever the reader stalls (disk, scheduler, a garbage collection); the
    kernel then drops frames (counted by :func:`rx_dropped`). 8 MiB holds several seconds of
    a full bus. Root may exceed ``net.core.rmem_max`` (SO_RCVBUFFORCE); others get at most
    that.
    """
    sock = getattr(bus, "socket", None)
    if not isinstance(sock, socket.socket):
        return None
    for option in (_SO_RCVBUFFORCE, socket.SO_RCVBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, size)
            break
        except OSError:
            continue
    return int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))


def rx_dropped(bus: can.BusABC) -> int | None:
    """Frames the kernel dropped from ``bus``'s receive queue so far (it was full), or
    ``None`` when the bus cannot tell (only :func:`open_bus`'s SocketCAN bus can)."""
    value = getattr(bus, "rx_dropped", None)
    return value if isinstance(value, int) else None


@dataclass(frozen=True)
class DecodedFrame:
    """A frame decoded with the DBC."""

    timestamp: float
    message: Message
    signals: dict[str, float | int | str]


def decode_frame(db: Database, msg: can.Message) -> DecodedFrame | None:
    """Decode ``msg`` with ``db``; ``None`` for identifiers the DBC does not define.

    Raises ``ValueError`` (from cantools) for a frame of a known identifier whose data does
    not fit the message (wrong length).
    """
    try:
        message = db.get_message_by_frame_id(msg.arbitration_id)
    except KeyError:
        return None
    if message.is_extended_frame != msg.is_extended_id:
        return None
    if len(msg.data) != message.length:
        raise ValueError(
            f"{message.name}: {len(msg.data)} data bytes, the DBC defines {message.length}"
        )
    decoded = message.decode(bytes(msg.data), decode_choices=True, scaling=True)
    if not isinstance(decoded, dict):  # only container messages decode to a list
        raise ValueError(f"{message.name}: container messages are not supported")
    signals = {k: v if isinstance(v, int | float) else str(v) for k, v in decoded.items()}
    return DecodedFrame(timestamp=msg.timestamp, message=message, signals=signals)


def encode_frame(db: Database, name: str, signals: dict[str, Any], **kwargs: Any) -> can.Message:
    """Encode ``signals`` of message ``name`` with the DBC into a python-can message."""
    message = db.get_message_by_name(name)
    data = message.encode(signals, strict=True)
    return can.Message(
        arbitration_id=message.frame_id,
        is_extended_id=message.is_extended_frame,
        data=data,
        is_fd=message.is_fd,
        **kwargs,
    )
