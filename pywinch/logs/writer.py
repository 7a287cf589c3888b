"""Writing CAN logs: candump ``-L`` (``.log``), Vector ASC (``.asc``) and BLF (``.blf``).

python-can's writers write the files, each with a correction:

- ``.log``: error frames are written the way ``candump -L`` does (error class in the
  identifier, the 8 detail bytes as data), where python-can's writes every error frame as
  a bare bus-error ``20000080#``, and remote frames with their requested length;
- ``.asc``: python-can (4.x) writes the header's milliseconds without zero padding
  (``13:05:25.1`` for 1 ms), which every reader, python-can's too, takes as 100 ms: the
  log reads back 99 ms late. It also dates the header when the file is opened while the
  frames' times count from the first frame. :class:`AscLogWriter` writes the header from
  the first frame's time, in whole milliseconds padded to three digits, and the frames
  relative to that, so the log reads back at the times written;
- ``.blf``: python-can stores frame times relative to the first frame's time, but writes a
  start time of zero into the header for a time that is not a Unix date (before 1990,
  e.g. plant seconds from 0): the log reads back shifted by the first frame's time (a log
  starting at 0.001 s reads 1 ms early). :class:`BlfLogWriter` then counts from 0.

On reading (:mod:`pywinch.logs.reader`) an ASC header with one or two millisecond digits
is taken as python-can wrote it; a BLF written by python-can itself has lost the offset
for good (the reader cannot know it).
"""

from __future__ import annotations

import datetime
import math
import re
from pathlib import Path
from typing import Any

import can

from pywinch.canerror import CAN_ERR_FLAG
from pywinch.errors import UsageError

__all__ = [
    "LOG_FORMATS",
    "LOG_SUFFIXES",
    "AscLogWriter",
    "BlfLogWriter",
    "CandumpLogWriter",
    "check_channel_name",
    "open_writer",
]

#: python-can's limit: a BLF time before this (1990) is "probably not a Unix timestamp".
_BLF_UNIX_FROM = 631152000

#: The log formats written, by suffix, with their names.
LOG_FORMATS = {".log": "candump -L", ".asc": "Vector ASC", ".blf": "Vector BLF"}
#: The suffixes of :data:`LOG_FORMATS`.
LOG_SUFFIXES = tuple(LOG_FORMATS)


#: An interface name a candump -L line can carry and every reader of pywinch reads back:
#: printable ASCII without a space, parentheses or "#" (Linux allows at most 15 bytes).
_CHANNEL_RE = re.compile(r"[!-~]+")


def check_channel_name(channel: str) -> str:
    """``channel`` if a ``.log`` line can carry it, else a :class:`UsageError` saying why
    (``"my can"`` would write lines that neither candump's tools nor ``decode`` read)."""
    if not _CHANNEL_RE.fullmatch(channel) or any(c in channel for c in "()#"):
        raise UsageError(
            f"channel {channel!r}: a candump -L line cannot carry it (use printable ASCII "
            "without spaces, parentheses or '#', e.g. vcan0)"
        )
    return channel


class CandumpLogWriter(can.CanutilsLogWriter):
    """python-can's ``candump -L`` writer, writing error and remote frames as candump does."""

    def _prefix(self, msg: can.Message) -> str:
        if self.last_timestamp is None:
            self.last_timestamp = msg.timestamp or 0.0
        timestamp = max(msg.timestamp or 0.0, self.last_timestamp)
        channel = msg.channel if msg.channel is not None else self.channel
        if isinstance(channel, int) or (isinstance(channel, str) and channel.isdigit()):
            channel = f"can{channel}"
        return f"({timestamp:f}) {channel}"

    def on_message_received(self, msg: can.Message) -> None:
        """Write one frame."""
        if msg.is_error_frame:
            # python-can writes every error frame as a bare bus error, "20000080#".
            error_id = CAN_ERR_FLAG | (msg.arbitration_id & 0x1FFFFFFF)
            data = bytes(msg.data).hex().upper()
            self.file.write(f"{self._prefix(msg)} {error_id:08X}#{data}\n")
        elif msg.is_remote_frame:
            # python-can writes a bare "R", losing the requested length; candump writes R<n>.
            ident = (
                f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
            )
            length = str(msg.dlc) if msg.dlc else ""
            direction = "R" if msg.is_rx else "T"
            self.file.write(f"{self._prefix(msg)} {ident}#R{length} {direction}\n")
        else:
            super().on_message_received(msg)


def asc_date(timestamp: float) -> str:
    """An ASC header date, local time, milliseconds padded to three digits."""
    dt = datetime.datetime.fromtimestamp(timestamp)
    return dt.strftime(f"%a %b %d %H:%M:%S.{dt.microsecond // 1000:03d} %Y")


class AscLogWriter(can.ASCWriter):
    """python-can's ASC writer with the header dated at the first frame, in padded
    milliseconds, and frame times relative to that date (see the module's doc)."""

    def __init__(self, file: Path, channel: int = 1) -> None:
        super().__init__(file, channel=channel)
        # python-can has written "date <now>" and two lines: written again at the first frame.
        self.file.seek(0)
        self.file.truncate()

    def log_event(self, message: str, timestamp: float | None = None) -> None:
        """One event line; the first one writes the header dated at its time."""
        if not message:
            return
        if not self.header_written:
            first = timestamp or 0.0
            # The header carries whole milliseconds: count the frames from the millisecond.
            self.started = self.last_timestamp = math.floor(first * 1000) / 1000
            date = asc_date(self.started)
            self.file.write(f"date {date}\nbase hex  timestamps absolute\n")
            self.file.write(f"internal events logged\nBegin Triggerblock {date}\n")
            self.header_written = True
            self.log_event("Start of measurement", self.started)
        if timestamp is None:
            timestamp = self.last_timestamp
        if timestamp >= self.started:
            timestamp -= self.started
        self.file.write(self.FORMAT_EVENT.format(timestamp=timestamp, message=message))

    def stop(self) -> None:
        """Close the file (a header even if no frame came)."""
        if not self.header_written and not self.file.closed:
            self.log_event("Start of measurement", 0.0)
        super().stop()


class BlfLogWriter(can.BLFWriter):
    """python-can's BLF writer, counting a log in plant time (not a Unix date) from 0 so
    that it reads back at the times written (see the module's doc)."""

    def _add_object(self, obj_type: int, data: bytes, timestamp: float | None = None) -> None:
        if self.start_timestamp is None and timestamp is not None and timestamp < _BLF_UNIX_FROM:
            self.start_timestamp = 0.0  # the header says 0 for such a time: count from it
        super()._add_object(obj_type, data, timestamp)


def open_writer(path: Path, channel: str = "vcan0") -> Any:
    """The python-can writer for ``path``'s suffix (``.log`` candump -L, ``.asc``, ``.blf``).

    ``channel`` is the interface name a ``.log`` line shows for a frame without a channel
    of its own (python-can's default, vcan0). Raises ``OSError`` when the file cannot be
    opened for writing."""
    suffix = path.suffix.lower()
    if suffix == ".log":
        return CandumpLogWriter(path, channel=check_channel_name(channel))
    if suffix == ".asc":
        return AscLogWriter(path)
    if suffix == ".blf":
        return BlfLogWriter(path)
    raise UsageError(f"{path}: unknown log format {suffix!r}; use one of {', '.join(LOG_SUFFIXES)}")
