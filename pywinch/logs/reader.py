"""Reading CAN logs line by line, keeping everything a technician needs to see.

ASC and BLF files are read with python-can's own readers (:class:`can.ASCReader`,
:class:`can.BLFReader`). Text logs made by can-utils' ``candump`` are read by the small
parser in this module instead of python-can's :class:`can.CanutilsLogReader`, because that
reader

- reads only the ``candump -L`` format, not candump's default (``  vcan0  123   [2]  11 22``)
  or timestamped (``-ta``, ``-tz``, ``-td``, ``-tA``) output, which is what a technician often
  has (a terminal copy, ``candump can0 > x.txt``);
- stops the whole iteration at the first line it cannot parse (a truncated last line, a
  line mangled by a serial console), where a technician needs the rest of the log;
- keeps only bus-error error frames: bus-off, controller and other error frames come back as
  ordinary extended data frames with the error flag dropped;
- gives no line numbers.

(cantools' ``logreader`` reads the default formats but drops every error frame.)

The parser accepts, per line, auto-detected (so a file may mix them):

- ``candump -L`` / ``-l``: ``(1700000000.123456) vcan0 123#1122`` with ``123##<flags><data>``
  for CAN FD, ``123#R`` / ``123#R5`` for remote requests, an optional ``_<dlc>`` after 8
  data bytes, and an optional trailing ``R``/``T`` direction (python-can's writer adds it);
- candump's default format and its ``-t`` variants: ``[(<time>)]  vcan0  123   [2]  11 22``,
  ``[03]`` (two digits) for CAN FD, ``remote request``, a trailing ``ERRORFRAME`` or ``-a``
  ASCII column, ``-x`` direction/flag columns, and the tab-indented explanation lines that
  ``-e`` prints after an error frame (skipped, not counted as malformed).

Every frame comes back as a :class:`can.Message`; an error frame has ``is_error_frame`` set
and its class mask in ``arbitration_id`` (the convention of python-can's socketcan and BLF
code). A line that is none of these is a :class:`LogEntry` with a ``problem``; it never
ends the reading.
"""

from __future__ import annotations

import datetime
import gzip
import os
import re
import sys
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, TextIO

from pywinch.canerror import CAN_ERR_FLAG
from pywinch.errors import Error, UsageError

if TYPE_CHECKING:
    import can

__all__ = [
    "CANDUMP_FRAME",
    "CANDUMP_FRAMES_RE",
    "CANDUMP_FRAME_BYTES_RE",
    "CANDUMP_FRAME_RE",
    "FD_LENGTHS",
    "LogEntry",
    "LogFormatError",
    "candump_entry",
    "check_log_path",
    "detect_format",
    "parse_candump_line",
    "read_candump_lines",
    "read_log",
]

_CAN: ModuleType | None = None


def _can() -> ModuleType:
    """python-can, imported on first use: ``import can`` costs 0.15-0.5 s (it imports every
    interface and asyncio), and a clean candump log decoded or replayed by the numpy readers
    never makes a can.Message."""
    global _CAN
    if _CAN is None:
        import can as module

        _CAN = module
    return _CAN


def _message(**fields: Any) -> can.Message:
    """A can.Message of ``fields``."""
    message: can.Message = _can().Message(**fields)
    return message


#: The payload lengths a CAN FD frame can have.
FD_LENGTHS = frozenset((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64))
_HEX = frozenset("0123456789abcdefABCDEF")


class LogFormatError(Error, ValueError):
    """A line is not a CAN frame in any format the parser knows; the message says why."""


@dataclass(frozen=True, slots=True)
class LogEntry:
    """One record of a log: a frame, or a line that is not one (``problem`` says why).

    ``line`` is the 1-based line number in a text log, the record number in ASC/BLF files
    (python-can's readers give no line numbers). ``timestamp`` is ``None`` when the log has
    none (candump's default format).
    """

    line: int
    message: can.Message | None
    timestamp: float | None = None
    problem: str | None = None
    text: str = ""


_HEX_RE = re.compile(r"[0-9A-Fa-f]+")
_SECONDS_RE = re.compile(r"[0-9]+(?:\.[0-9]+)?")

#: The line a winch log is made of: candump ``-L``'s classical data frame with an 11-bit
#: identifier, with python-can's optional trailing direction. Groups: time, interface,
#: identifier (3 hex digits, at most 7FF), data (0 to 8 hex bytes), direction (R, T or
#: absent). The one candump pattern of pywinch: this module's parser takes the common line
#: in one match with it, the diagnosis's frame reader
#: (:func:`pywinch.diagnosis.replay.frames_from_log`) and the array reader
#: (:mod:`pywinch.logs.arrays`) use its compiled forms below; every other line goes to the
#: full parser.
#: The interface is printable ASCII without a space (``[!-~]``, the same in text and bytes:
#: ``\S`` is not, it takes ``\x1c``-``\x1f`` and non-ASCII spaces as non-space only in
#: bytes), the digits ASCII; so the text parser, the bytes reader and the numpy reader of
#: :mod:`pywinch.logs.arrays` accept exactly the same lines (a hypothesis test checks it).
CANDUMP_FRAME = (
    r"\(([0-9]+\.[0-9]+)\) ([!-~]+) "
    r"([0-7][0-9A-Fa-f]{2})#((?:[0-9A-Fa-f]{2}){0,8})(?: ([RT]))?[ \t\r]*$"
)
#: :data:`CANDUMP_FRAME` for text lines.
CANDUMP_FRAME_RE = re.compile(CANDUMP_FRAME)
#: :data:`CANDUMP_FRAME` for raw lines (bytes, one line a match).
CANDUMP_FRAME_BYTES_RE = re.compile(CANDUMP_FRAME.encode())
#: :data:`CANDUMP_FRAME` over a whole file's bytes (``findall``: one match a line).
CANDUMP_FRAMES_RE = re.compile(b"^" + CANDUMP_FRAME.encode(), re.MULTILINE)


def _is_hex(text: str) -> bool:
    return _HEX_RE.fullmatch(text) is not None


def _parse_id(text: str) -> tuple[int, bool, bool]:
    """(identifier or error class mask, extended, error frame) from 3 or 8 hex digits."""
    if not _is_hex(text) or len(text) not in (3, 8):
        raise LogFormatError(f"identifier {text!r} is not 3 or 8 hex digits")
    value = int(text, 16)
    if len(text) == 3:
        if value > 0x7FF:
            raise LogFormatError(f"standard identifier {text} is above 7FF")
        return value, False, False
    if value & CAN_ERR_FLAG:
        return value & 0x1FFFFFFF, False, True
    if value > 0x1FFFFFFF:
        raise LogFormatError(f"extended identifier {text} is above 1FFFFFFF")
    return value, True, False


def _make(
    can_id: tuple[int, bool, bool],
    data: bytes,
    *,
    timestamp: float | None,
    channel: str,
    fd: bool = False,
    flags: int = 0,
    remote_dlc: int | None = None,
    is_rx: bool = True,
) -> can.Message:
    ident, extended, error = can_id
    if error:
        return _message(
            timestamp=timestamp or 0.0,
            arbitration_id=ident,
            is_extended_id=False,
            is_error_frame=True,
            data=data,
            channel=channel,
            check=False,
        )
    if remote_dlc is not None:
        return _message(
            timestamp=timestamp or 0.0,
            arbitration_id=ident,
            is_extended_id=extended,
            is_remote_frame=True,
            dlc=remote_dlc,
            channel=channel,
            is_rx=is_rx,
            check=False,
        )
    if fd:
        if len(data) not in FD_LENGTHS:
            raise LogFormatError(f"{len(data)} bytes is not a CAN FD length")
    elif len(data) > 8:
        raise LogFormatError(f"{len(data)} data bytes in a classical CAN frame")
    return _message(
        timestamp=timestamp or 0.0,
        arbitration_id=ident,
        is_extended_id=extended,
        is_fd=fd,
        bitrate_switch=bool(flags & 0x1),
        error_state_indicator=bool(flags & 0x2),
        data=data,
        channel=channel,
        is_rx=is_rx,
        check=False,
    )


def _timestamp(text: str) -> float:
    """``(1700000000.123456)`` or ``(2026-12-01 12:00:00.123456)`` (``-tA``, local time)."""
    inner = text[1:-1]
    if _SECONDS_RE.fullmatch(inner):  # not float()'s "inf", "nan", "1e9", "1_0", non-ASCII digits
        return float(inner)
    try:
        return datetime.datetime.strptime(inner, "%Y-%m-%d %H:%M:%S.%f").timestamp()
    except ValueError:
        raise LogFormatError(f"timestamp {text!r} is not a number or date") from None


def _parse_compact(fields: list[str]) -> tuple[float, can.Message]:
    """``(t) iface ID#DATA [R|T]`` (candump -L)."""
    if len(fields) == 4:
        if fields[3] not in ("R", "T"):
            raise LogFormatError(f"unexpected {fields[3]!r} after the frame")
    elif len(fields) != 3:
        raise LogFormatError("a candump -L line has 3 fields: (time) interface frame")
    if not (fields[0].startswith("(") and fields[0].endswith(")")):
        raise LogFormatError("no (timestamp) at the start")
    timestamp = _timestamp(fields[0])
    ident, _, payload = fields[2].partition("#")
    can_id = _parse_id(ident)
    is_rx = len(fields) != 4 or fields[3] == "R"
    channel = fields[1]
    if payload.startswith("#"):  # CAN FD: ##<flags nibble><data>
        if len(payload) < 2 or payload[1] not in _HEX:
            raise LogFormatError("CAN FD frame without its flags digit")
        data = payload[2:]
        if (data and not _is_hex(data)) or len(data) % 2:
            raise LogFormatError(f"data {data!r} is not whole hex bytes")
        return timestamp, _make(
            can_id,
            bytes.fromhex(data),
            timestamp=timestamp,
            channel=channel,
            fd=True,
            flags=int(payload[1], 16),
            is_rx=is_rx,
        )
    if payload[:1] in ("R", "r"):
        rest = payload[1:].split("_")[0]
        if rest and (not rest.isdigit() or int(rest) > 8):
            raise LogFormatError(f"remote request length {rest!r} is not 0..8")
        return timestamp, _make(
            can_id,
            b"",
            timestamp=timestamp,
            channel=channel,
            remote_dlc=int(rest or 0),
            is_rx=is_rx,
        )
    data, _, dlc = payload.partition("_")
    if dlc and not (len(dlc) == 1 and dlc in "9ABCDEFabcdef" and len(data) == 16):
        raise LogFormatError(f"bad DLC suffix _{dlc}")
    if (data and not _is_hex(data)) or len(data) % 2:
        raise LogFormatError(f"data {data!r} is not whole hex bytes")
    return timestamp, _make(
        can_id, bytes.fromhex(data), timestamp=timestamp, channel=channel, is_rx=is_rx
    )


def _parse_long(fields: list[str]) -> tuple[float | None, can.Message]:
    """``[(t)]  iface  [-x columns]  ID  [n]  bytes… [ERRORFRAME|'ascii']`` (candump default)."""
    timestamp: float | None = None
    i = 0
    if fields[0].startswith("("):
        stamp = fields[0]
        if not stamp.endswith(")") and len(fields) > 1 and fields[1].endswith(")"):
            stamp, i = f"{fields[0]} {fields[1]}", 1  # -tA: (date time)
        if not stamp.endswith(")"):
            raise LogFormatError(f"unterminated timestamp {stamp!r}")
        timestamp = _timestamp(stamp)
        i += 1
    if len(fields) < i + 3:
        raise LogFormatError("too few fields for a candump line")
    channel = fields[i]
    i += 1
    if fields[i] in ("RX", "TX") and len(fields) > i + 3:  # candump -x: dir, BRS, ESI columns
        i += 3
    can_id = _parse_id(fields[i])
    bracket = fields[i + 1]
    if not (bracket.startswith("[") and bracket.endswith("]") and bracket[1:-1].isdigit()):
        raise LogFormatError(f"length field {bracket!r} is not [n]")
    length = int(bracket[1:-1])
    fd = len(bracket) == 4  # FD lengths are printed with two digits: [03], [64]
    rest = fields[i + 2 :]
    if rest[:2] == ["remote", "request"]:
        if length > 8 or len(rest) > 2:
            raise LogFormatError("bad remote request")
        return timestamp, _make(
            can_id, b"", timestamp=timestamp, channel=channel, remote_dlc=length
        )
    data_fields, tail = rest[:length], rest[length:]
    if len(data_fields) < length or not all(len(b) == 2 and _is_hex(b) for b in data_fields):
        raise LogFormatError(f"expected {length} hex data bytes")
    if tail and not (tail == ["ERRORFRAME"] or tail[0].startswith("'")):
        raise LogFormatError(f"unexpected {' '.join(tail)!r} after the data")
    data = bytes.fromhex("".join(data_fields))
    return timestamp, _make(can_id, data, timestamp=timestamp, channel=channel, fd=fd)


def parse_candump_line(line: str) -> tuple[float | None, can.Message]:
    """Parse one line of candump output (any of its formats) into (timestamp, message).

    Raises :class:`LogFormatError` for a line that is not a frame.
    """
    fast = CANDUMP_FRAME_RE.match(line)
    if fast is not None:
        stamp, channel, ident, data, direction = fast.groups()
        timestamp = float(stamp)
        return timestamp, _message(
            timestamp=timestamp,
            arbitration_id=int(ident, 16),
            is_extended_id=False,
            data=bytes.fromhex(data),
            channel=channel,
            is_rx=direction != "T",
            check=False,
        )
    fields = line.split()
    if not fields:
        raise LogFormatError("empty line")
    if len(fields) <= 4 and len(fields) >= 3 and "#" in fields[2]:
        return _parse_compact(fields)
    return _parse_long(fields)


def candump_entry(number: int, raw: str, after_error: bool) -> tuple[LogEntry | None, bool]:
    """Line ``number`` of candump text as a :class:`LogEntry` (None for a blank line, or an
    ``-e`` explanation line after an error frame: ``after_error``), and whether the next
    line follows an error frame. The one step of :func:`read_candump_lines`."""
    if not raw.strip():
        return None, after_error
    if after_error and raw.startswith("\t"):
        return None, after_error  # candump -e: the explanation of the error frame above
    text = raw.rstrip("\r\n")
    try:
        timestamp, message = parse_candump_line(text)
    except (LogFormatError, ValueError) as exc:
        return LogEntry(line=number, message=None, problem=str(exc), text=text), False
    entry = LogEntry(line=number, message=message, timestamp=timestamp, text=text)
    return entry, bool(message.is_error_frame)


def read_candump_lines(lines: Iterable[str], first_line: int = 1) -> Iterator[LogEntry]:
    """Parse candump text lines; blank lines and ``-e`` explanation lines are skipped."""
    after_error = False
    for number, raw in enumerate(lines, first_line):
        entry, after_error = candump_entry(number, raw, after_error)
        if entry is not None:
            yield entry


def check_log_path(path: str | Path) -> Path:
    """``path`` as a Path if it names a readable file, else a :class:`UsageError` that says
    what it is instead (missing, a directory, unreadable)."""
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{p}: no such file")
    if p.is_dir():
        raise UsageError(f"{p}: is a directory, not a log file")
    if not os.access(p, os.R_OK):
        raise UsageError(f"{p}: permission denied")
    return p


#: What reading a damaged gzip file raises (a truncated stream, a bad CRC, not gzip at all).
_GZIP_DAMAGE = (EOFError, gzip.BadGzipFile, zlib.error)


def _gzip_damaged(path: Path, exc: BaseException, after: str = "") -> LogFormatError:
    what = (
        "the compressed stream ends early (a truncated .gz file)"
        if isinstance(exc, EOFError)
        else f"not a readable gzip file ({exc})"
    )
    return LogFormatError(f"{path}: {what}{after}")


def detect_format(path: Path) -> str:
    """``"blf"``, ``"asc"`` or ``"candump"``, from the content (suffixes can lie).

    Raises :class:`LogFormatError` for a ``.gz`` file that is damaged in its first bytes."""
    opener = gzip.open if path.suffix.lower() == ".gz" else open
    try:
        with opener(path, "rb") as stream:
            head = stream.read(4096)
    except _GZIP_DAMAGE as exc:
        raise _gzip_damaged(path, exc) from None
    if head.startswith(b"LOGG"):
        return "blf"
    for raw in head.splitlines():
        word = raw.strip().split(b" ", 1)[0].lower()
        if not word:
            continue
        return "asc" if word in (b"date", b"base", b"begin") else "candump"
    return "candump"


_ASC_CLOCK_RE = re.compile(r"(\d{1,2}:\d{2}:\d{2})\.(\d{1,2})(?=\s)")


def _asc_reader(text: TextIO) -> Iterable[can.Message]:
    """python-can's ASC reader taking a header time with one or two fraction digits as
    python-can's writer wrote it: milliseconds without their zero padding (``.1`` is 1 ms,
    not 100 ms; see :mod:`pywinch.logs.writer`)."""
    base: Any = _can().ASCReader

    class _AscReader(base):  # type: ignore[misc]
        @staticmethod
        def _datetime_to_timestamp(datetime_string: str) -> float:
            padded = _ASC_CLOCK_RE.sub(lambda m: f"{m[1]}.{int(m[2]):03d}", datetime_string)
            return float(base._datetime_to_timestamp(padded))

    reader: Iterable[can.Message] = _AscReader(text, relative_timestamp=False)
    return reader


def _read_python_can(reader: Iterable[can.Message], path: Path) -> Iterator[LogEntry]:
    number = 0
    try:
        for number, message in enumerate(reader, 1):
            yield LogEntry(line=number, message=message, timestamp=message.timestamp)
    except _GZIP_DAMAGE as exc:
        raise _gzip_damaged(path, exc, f" after record {number}") from None
    except Exception as exc:  # python-can's readers raise many types on a damaged file
        yield LogEntry(
            line=number + 1,
            message=None,
            problem=f"python-can's reader stopped here: {type(exc).__name__}: {exc}",
        )


def _open_text(path: Path) -> TextIO:
    if path.suffix.lower() == ".gz":
        return gzip.open(path, "rt", errors="replace")
    return open(path, errors="replace")


def read_log(source: str | Path, stdin: TextIO | None = None) -> Iterator[LogEntry]:
    """Every record of a log file (``"-"`` for standard input, read as candump text).

    The format is detected from the content: BLF (python-can's reader), ASC (python-can's
    reader, also ``.asc.gz``) or candump text in any of its formats (this module's parser,
    also ``.gz``). Raises ``OSError`` (e.g. ``FileNotFoundError``) before the first record.
    """
    if str(source) == "-":
        yield from read_candump_lines(stdin if stdin is not None else sys.stdin)
        return
    path = Path(source)
    kind = detect_format(path)
    if kind == "blf":
        try:
            reader = _can().BLFReader(path)
        except OSError:
            raise
        except Exception as exc:  # struct.error, BLFParseError, ValueError from its dates
            # python-can reads the header with struct: a short or damaged one raises.
            raise LogFormatError(f"{path}: not a readable BLF file: its header is "
                                 f"short or damaged ({exc})") from None  # fmt: skip
        count = 0
        for entry in _read_python_can(reader, path):
            count += entry.message is not None
            yield entry
        expected = int(getattr(reader, "object_count", 0) or 0)
        if count < expected:  # python-can stops silently at a truncated container
            yield LogEntry(
                line=count + 1,
                message=None,
                problem=f"BLF file truncated: its header counts {expected} objects, "
                f"{count} frames could be read",
            )
        return
    with _open_text(path) as text:
        if kind == "asc":
            yield from _read_python_can(_asc_reader(text), path)
            return
        line = 0
        try:
            for entry in read_candump_lines(text):
                line = entry.line
                yield entry
        except _GZIP_DAMAGE as exc:
            raise _gzip_damaged(path, exc, f" after line {line}") from None
