"""A log's frames for the diagnosis, and what in it was not a usable frame.

:func:`frames_from_log` reads any log (candump in any format, .gz, ASC, BLF) as
(timestamp, id, data) of its classical data frames, counting in :class:`LogProblems` the
lines that are not one (malformed, error and remote frames, extended or FD identifiers)
and the timestamps that go backwards. The replay (:mod:`pywinch.diagnosis.replay`) reads
the same frames, as arrays, piece by piece (:func:`candump_frames` for the pieces of a
candump file numpy cannot read).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np
import numpy.typing as npt

from pywinch.diagnosis.session import Frame
from pywinch.logs.reader import detect_format

__all__ = ["LogProblems", "candump_frames", "frames_from_log", "lines_of"]


@dataclass
class LogProblems:
    """What in a log was not a usable frame."""

    malformed: int = 0
    error_frames: int = 0
    remote: int = 0
    extended_or_fd: int = 0
    backwards: int = 0  # frames whose timestamp is before the previous frame's
    backwards_lines: list[int] = field(default_factory=list)  # their lines, the first 20
    last_time: float | None = None

    def times_seen(self, first_line: int, times: npt.NDArray[np.float64]) -> None:
        """:meth:`time_seen` for the frames of consecutive lines from ``first_line`` on."""
        if not len(times):
            return
        last = times[0] if self.last_time is None else self.last_time
        jumps = np.flatnonzero(np.diff(times, prepend=last) < 0)
        self.backwards += len(jumps)
        room = 20 - len(self.backwards_lines)
        if room > 0:
            self.backwards_lines += (jumps[:room] + first_line).tolist()
        self.last_time = float(times[-1])

    def time_seen(self, line: int, timestamp: float) -> None:
        """Count ``timestamp`` (of the frame at ``line``) if it goes back in time."""
        if self.last_time is not None and timestamp < self.last_time:
            self.backwards += 1
            if len(self.backwards_lines) < 20:
                self.backwards_lines.append(line)
        self.last_time = timestamp

    def backwards_note(self) -> str | None:
        """One line on the timestamps that jump backwards (None: none do)."""
        if not self.backwards:
            return None
        shown = ", ".join(str(n) for n in self.backwards_lines)
        more = " …" if self.backwards > len(self.backwards_lines) else ""
        return (
            f"time goes backwards ({self.backwards} frames earlier than the one before) "
            f"at lines: {shown}{more}"
        )


def frames_from_log(path: str | Path, problems: LogProblems | None = None) -> Iterator[Frame]:
    """(timestamp, id, data) of every classical data frame of a candump/ASC/BLF log."""
    from pywinch.logs.reader import read_log

    probs = problems if problems is not None else LogProblems()
    p = Path(path)
    if str(path) != "-" and p.suffix.lower() != ".gz" and detect_format(p) == "candump":
        with p.open("rb") as fh:
            yield from candump_frames(fh, 1, probs)
        return
    for k, entry in enumerate(read_log(path)):
        frame = _usable(entry.message, entry.timestamp, k, probs)
        if frame is not None:
            if entry.timestamp is not None:
                probs.time_seen(entry.line, frame[0])
            yield frame


def candump_frames(lines: Iterable[bytes], first: int, probs: LogProblems) -> Iterator[Frame]:
    """The frames of raw candump lines (the first is line ``first``): the one candump
    pattern for the common line, the full parser for any other; problems counted."""
    from pywinch.logs.reader import CANDUMP_FRAME_BYTES_RE, read_candump_lines

    for number, line in enumerate(lines, first):
        m = CANDUMP_FRAME_BYTES_RE.match(line)
        if m is not None:
            stamp = float(m[1])
            probs.time_seen(number, stamp)
            yield (stamp, int(m[3], 16), bytes.fromhex(m[4].decode()))
            continue
        text = line.decode("utf-8", "replace")
        for entry in read_candump_lines([text], number):
            frame = _usable(entry.message, entry.timestamp, number, probs)
            if frame is not None:
                if entry.timestamp is not None:
                    probs.time_seen(number, frame[0])
                yield frame


def lines_of(data: bytes) -> Iterator[bytes]:
    """The lines of ``data`` with their newlines, as a file iterates them (only b"\\n")."""
    start = 0
    while start < len(data):
        end = data.find(b"\n", start) + 1 or len(data)
        yield data[start:end]
        start = end


def _usable(
    msg: can.Message | None, timestamp: float | None, k: int, probs: LogProblems
) -> Frame | None:
    if msg is None:
        probs.malformed += 1
        return None
    if msg.is_error_frame:
        probs.error_frames += 1
        return None
    if msg.is_remote_frame:
        probs.remote += 1
        return None
    if msg.is_extended_id or msg.is_fd:
        probs.extended_or_fd += 1
        return None
    ts = timestamp if timestamp is not None else k * 1e-4
    return (float(ts), int(msg.arbitration_id), bytes(msg.data))
