"""A candump ``-L`` log read straight into arrays, for the offline fast path.

A winch log is millions of lines of one form, ``(seconds.micros) iface 123#DATA`` with an
optional direction. :func:`candump_arrays` reads them with numpy over the raw bytes (no
Python object per line), else with the one candump frame pattern of
:mod:`pywinch.logs.reader` over the whole file; it returns None when any line is something
else (the caller then reads the log frame by frame with the full parser).
:class:`FrameArrays` is what the fast path of the diagnosis
(:func:`pywinch.diagnosis.bulk.assemble_clean`) works on.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pywinch.logs.reader import CANDUMP_FRAMES_RE

__all__ = [
    "READ_CHUNK",
    "CandumpLines",
    "FrameArrays",
    "candump_arrays",
    "candump_chunks",
    "candump_lines",
    "frame_arrays",
    "frame_bytes",
]


@dataclass(frozen=True)
class FrameArrays:
    """A log's frames as arrays: time, identifier, length, little-endian payload."""

    time: npt.NDArray[np.float64]
    frame_id: npt.NDArray[np.int64]
    length: npt.NDArray[np.int64]
    payload: npt.NDArray[np.uint64]


def frame_arrays(frames: list[tuple[float, int, bytes]]) -> FrameArrays:
    """Arrays of (time, id, data) tuples."""
    n = len(frames)
    t = np.fromiter((f[0] for f in frames), dtype=np.float64, count=n)
    ids = np.fromiter((f[1] for f in frames), dtype=np.int64, count=n)
    lens = np.fromiter((len(f[2]) for f in frames), dtype=np.int64, count=n)
    pay = np.fromiter(
        (int.from_bytes(f[2][:8], "little") for f in frames), dtype=np.uint64, count=n
    )
    return FrameArrays(t, ids, lens, pay)


def candump_arrays(
    path: Path, progress: Callable[[float], None] | None = None
) -> FrameArrays | None:
    """A candump -L log read straight into arrays: numpy over the raw bytes for the common
    lines, else one multiline regex; None if any line is not a classical 11-bit data frame
    (the caller then reads it frame by frame, with the full parser of pywinch.logs.reader)."""
    fast = _numpy_parse_file(path, progress=progress)
    if fast is not None:
        return fast
    buf = path.read_bytes()
    rows = CANDUMP_FRAMES_RE.findall(buf)
    lines = buf.count(b"\n") + (0 if buf.endswith(b"\n") or not buf else 1)
    if len(rows) != lines or not rows:
        return None  # a line that is no frame, or a blank one (frame k is on line k + 1)
    n = len(rows)
    t = np.array([r[0] for r in rows]).astype(np.float64)
    digits = np.frombuffer(b"".join(r[2] for r in rows), dtype=np.uint8).reshape(n, 3)
    nibble = np.where(digits <= ord("9"), digits - ord("0"), (digits | 0x20) - ord("a") + 10)
    ids = (nibble[:, 0].astype(np.int64) << 8) | (nibble[:, 1] << 4) | nibble[:, 2]
    data = [r[3] for r in rows]
    lens = np.fromiter(map(len, data), dtype=np.int64, count=n) // 2
    joined = b"".join(d.ljust(16, b"0") for d in data)
    pay = np.frombuffer(bytes.fromhex(joined.decode()), dtype="<u8").astype(np.uint64)
    return FrameArrays(t, ids, lens, pay)


_HEX = np.full(256, -1, dtype=np.int16)
_HEX[np.frombuffer(b"0123456789", dtype=np.uint8)] = np.arange(10)
_HEX[np.frombuffer(b"abcdef", dtype=np.uint8)] = np.arange(10, 16)
_HEX[np.frombuffer(b"ABCDEF", dtype=np.uint8)] = np.arange(10, 16)
_DIGIT = np.full(256, -1, dtype=np.int64)
_DIGIT[np.frombuffer(b"0123456789", dtype=np.uint8)] = np.arange(10)
_POW10 = 10 ** np.arange(12, dtype=np.int64)
_PAD = np.zeros(20, dtype=np.uint8)


# Bytes parsed at a time: temporaries stay in the cache and in reused heap memory; one pass
# over a whole log page-faults every temporary array in (measured: 1.1 s instead of 0.25 s
# for a 26 MB log; 256 KiB to 1 MiB chunks are equally fast).
_CHUNK = 1 << 19


def _numpy_parse_file(
    path: Path, chunk: int = _CHUNK, progress: Callable[[float], None] | None = None
) -> FrameArrays | None:
    """``_numpy_parse`` over a file, a chunk of whole lines at a time (``progress``: the
    fraction of the file read, after each chunk)."""
    parts: list[FrameArrays] = []
    carry = b""
    total = max(1, path.stat().st_size)
    done = 0
    with path.open("rb") as fh:
        while block := fh.read(chunk):
            done += len(block)
            if progress is not None:
                progress(done / total)
            data = carry + block
            cut = data.rfind(b"\n") + 1
            carry = data[cut:]
            if cut:
                part = _numpy_parse(memoryview(data)[:cut])
                if part is None:
                    return None
                parts.append(part)
    if carry or not parts:
        return None  # no final newline, or empty: the regex path decides
    return FrameArrays(
        np.concatenate([p.time for p in parts]),
        np.concatenate([p.frame_id for p in parts]),
        np.concatenate([p.length for p in parts]),
        np.concatenate([p.payload for p in parts]),
    )


def _numpy_parse(buf: bytes | memoryview) -> FrameArrays | None:
    """The common case with numpy over the raw bytes, no per-line Python objects: every
    line `(seconds.micros) iface 123#DATA` with an optional direction. None otherwise.

    Every field is read by indexing fixed-width windows of the bytes by line (a 2-D copy of
    a few bytes a line) and checked before it is used, so a line that is not exactly of this
    form sends the whole log to the regex and then the full parser."""
    a = np.frombuffer(buf, dtype=np.uint8)
    if not len(a) or a[-1] != ord("\n"):
        return None
    nl = np.flatnonzero(a == ord("\n"))
    start = np.concatenate(([0], nl[:-1] + 1))
    n = len(nl)
    close = np.flatnonzero(a == ord(")"))
    hashes = np.flatnonzero(a == ord("#"))
    if len(close) != n or len(hashes) != n or not (a[start] == ord("(")).all():
        return None  # one ")" and one "#" per line (CAN FD "##" or stray text: frame path)
    if not ((close > start) & (hashes > close) & (hashes < nl) & (close < nl)).all():
        return None
    if not ((a[close - 7] == ord(".")) & (a[hashes - 4] == ord(" "))).all():
        return None
    # ") " then the interface: printable ASCII without a space, at least one byte (the
    # pattern's [!-~]+): count the bytes outside it between ") " and " ID#".
    if not ((a[close + 1] == ord(" ")) & (hashes - 4 > close + 2)).all():
        return None
    outside = np.concatenate(([0], np.cumsum((a < 0x21) | (a > 0x7E))))
    if (outside[hashes - 4] - outside[close + 2]).any():
        return None
    width = close - 8 - start  # digits of the whole seconds
    if (width < 1).any() or (width > 12).any():
        return None
    # Fixed-width windows of the bytes (a view; indexing it by line copies 16-20 bytes a
    # line): the whole seconds right-aligned before the ".", places beyond a line masked.
    # windows[k + 20] is a[k : k + 20] (padded at both ends).
    padded = np.concatenate((_PAD, a, _PAD))
    windows = np.lib.stride_tricks.sliding_window_view(padded, 20)
    stamp = windows[close]  # the 20 characters before ")": "…ssss.uuuuuu"
    places = np.arange(12)
    inside = places[None, :] < width[:, None]
    digits = _DIGIT[stamp[:, 12:0:-1]]  # seconds, from the ones place leftwards
    if (inside & (digits < 0)).any():
        return None
    seconds = (np.where(inside, digits, 0) * _POW10).sum(axis=1)
    micro_digits = _DIGIT[stamp[:, 14:20]]
    if (micro_digits < 0).any():
        return None
    micros = seconds * 1_000_000 + (micro_digits * _POW10[5::-1]).sum(axis=1)
    if micros.max() >= 1 << 53:
        return None  # past the year 2255: micros / 1e6 would round twice
    t = micros / 1e6  # exact integer / 1e6: correctly rounded, as float("s.uuuuuu")
    ident = _HEX[windows[hashes + 17][:, :3]].astype(np.int64)
    if (ident < 0).any() or (ident[:, 0] > 7).any():
        return None
    frame_id = (ident[:, 0] << 8) | (ident[:, 1] << 4) | ident[:, 2]
    direction = (a[nl - 2] == ord(" ")) & ((a[nl - 1] == ord("T")) | (a[nl - 1] == ord("R")))
    end = np.where(direction, nl - 2, nl)
    nibbles = end - hashes - 1
    if (nibbles < 0).any() or (nibbles > 16).any() or (nibbles % 2).any():
        return None
    used = np.arange(16)[None, :] < nibbles[:, None]
    hexes = _HEX[windows[hashes + 21][:, :16]]
    if (used & (hexes < 0)).any():
        return None
    hexes = np.where(used, hexes, 0).astype(np.uint8)
    octets = np.ascontiguousarray((hexes[:, 0::2] << 4) | hexes[:, 1::2])
    payload = octets.view("<u8").ravel().astype(np.uint64)
    return FrameArrays(t, frame_id, (nibbles // 2).astype(np.int64), payload)


def frame_bytes(fa: FrameArrays, k: int) -> bytes:
    """The data of frame k."""
    return int(fa.payload[k]).to_bytes(8, "little")[: int(fa.length[k])]


#: Bytes of a candump file :func:`candump_chunks` reads at a time (some 30,000 frames: the
#: progress bar moves every megabyte).
READ_CHUNK = 1 << 20


def candump_chunks(
    path: Path,
    lines: Callable[[bytes, int], FrameArrays],
    chunk: int = READ_CHUNK,
    piece: int = _CHUNK,
    parsed: Callable[[FrameArrays, int], None] | None = None,
) -> Iterator[tuple[FrameArrays, int]]:
    """A candump file's frames as arrays, ``chunk`` bytes of whole lines at a time, each
    with the bytes read so far: numpy over the raw bytes (``piece`` bytes at a time) where
    every line is a classical 11-bit data frame of the common form, else ``lines(data,
    first_line)`` (the caller's full parser, which counts what is not a frame) for the
    piece that is not; ``parsed(arrays, first_line)`` is told of the pieces numpy read.
    Memory is a chunk's, whatever the file's length; the pieces concatenated are the file
    (a last line without its newline is handed to ``lines``)."""
    carry = b""
    line = 1  # the number of the first line of the next piece
    done = 0
    with path.open("rb") as fh:
        while True:
            block = fh.read(chunk)
            done += len(block)
            data = carry + block
            cut = data.rfind(b"\n") + 1 if block else len(data)  # at the end: all that is left
            carry = data[cut:]
            parts: list[FrameArrays] = []
            start = 0
            while start < cut:
                end = min(cut, start + piece)
                if end < cut:  # whole lines (a line longer than a piece: to its end)
                    nl = data.rfind(b"\n", start, end)
                    if nl < 0:
                        nl = data.find(b"\n", end, cut)
                    end = nl + 1 if nl >= 0 else cut
                fast = _numpy_parse(memoryview(data)[start:end])
                if fast is not None:
                    if parsed is not None:
                        parsed(fast, line)
                    parts.append(fast)
                    line += len(fast.time)  # one frame a line
                else:
                    parts.append(lines(data[start:end], line))
                    line += data.count(b"\n", start, end)
                start = end
            if parts:
                yield _concat(parts), done
            if not block:
                return


def _concat(parts: list[FrameArrays]) -> FrameArrays:
    if len(parts) == 1:
        return parts[0]
    return FrameArrays(
        np.concatenate([p.time for p in parts]),
        np.concatenate([p.frame_id for p in parts]),
        np.concatenate([p.length for p in parts]),
        np.concatenate([p.payload for p in parts]),
    )


@dataclass(frozen=True)
class CandumpLines:
    """The lines of a block of candump text, each parsed by numpy where it can be.

    ``ok[k]`` says line k is a classical 11-bit data frame ``(seconds.micros) iface
    123#DATA`` (optional `` R``/`` T``) on the block's first such line's interface
    ``channel``; its time, identifier, length and payload are then those of the frame
    (exactly what :func:`pywinch.logs.reader.parse_candump_line` makes of it). Every other
    line (another interface, another format, no frame at all) has ``ok`` False and is left
    to the full parser. ``start`` and ``end``: each line's byte offsets (end at its ``\\n``).
    """

    ok: npt.NDArray[np.bool_]
    start: npt.NDArray[np.int64]
    end: npt.NDArray[np.int64]
    channel: bytes
    frames: FrameArrays


def _first_in_line(
    pos: npt.NDArray[np.intp], start: npt.NDArray[np.intp], nl: npt.NDArray[np.intp]
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """Per line: the first of the sorted positions ``pos`` in it, and how many there are."""
    first = np.searchsorted(pos, start)
    count = np.searchsorted(pos, nl) - first
    return pos[np.minimum(first, len(pos) - 1)], count


def candump_lines(buf: bytes | memoryview) -> CandumpLines:
    """Parse a block of whole lines (it ends with ``\\n`` and holds no ``\\r``) line by line
    with numpy: the checks of ``_numpy_parse``, per line instead of for the whole block."""
    a = np.frombuffer(buf, dtype=np.uint8)
    nl = np.flatnonzero(a == ord("\n"))
    n = len(nl)
    start = np.concatenate(([0], nl[:-1] + 1)).astype(np.intp)
    close_all = np.flatnonzero(a == ord(")"))
    hash_all = np.flatnonzero(a == ord("#"))
    empty = np.zeros(n, dtype=np.float64), np.zeros(n, dtype=np.int64)
    none = CandumpLines(
        np.zeros(n, dtype=np.bool_), start.astype(np.int64), nl.astype(np.int64), b"",
        FrameArrays(empty[0], empty[1], empty[1], np.zeros(n, dtype=np.uint64)),
    )  # fmt: skip
    if n == 0 or len(close_all) == 0 or len(hash_all) == 0:
        return none
    close, n_close = _first_in_line(close_all, start, nl)
    hashes, n_hash = _first_in_line(hash_all, start, nl)
    # windows[k + 20] is a[k : k + 20], padded at both ends: every index below stays inside.
    padded = np.concatenate((_PAD, a, _PAD))
    windows = np.lib.stride_tricks.sliding_window_view(padded, 20)

    def at(pos: npt.NDArray[np.intp]) -> npt.NDArray[np.uint8]:
        return padded[pos + 20]

    ok = (n_close == 1) & (n_hash == 1) & (at(start) == ord("("))
    ok &= (close > start) & (hashes > close) & (hashes < nl)
    ok &= (at(close - 7) == ord(".")) & (at(hashes - 4) == ord(" "))
    ok &= (at(close + 1) == ord(" ")) & (hashes - 4 > close + 2)
    # The interface: printable ASCII without a space, all of it the first good line's.
    outside = np.concatenate(([0], np.cumsum((a < 0x21) | (a > 0x7E))))
    lo = np.clip(close + 2, 0, len(a))
    hi = np.clip(hashes - 4, 0, len(a))
    ok &= (outside[hi] - outside[lo]) == 0
    width = close - 8 - start  # digits of the whole seconds
    ok &= (width >= 1) & (width <= 12)
    if not ok.any():
        return none
    first = int(np.argmax(ok))
    channel = bytes(a[close[first] + 2 : hashes[first] - 4])
    size = len(channel)
    if size > 20:
        return none
    ok &= (hi - lo) == size
    ok &= (windows[close + 22][:, :size] == np.frombuffer(channel, dtype=np.uint8)).all(axis=1)
    stamp = windows[close]  # the 20 characters before ")": "…ssss.uuuuuu"
    inside = np.arange(12)[None, :] < width[:, None]
    digits = _DIGIT[stamp[:, 12:0:-1]]  # seconds, from the ones place leftwards
    ok &= ~(inside & (digits < 0)).any(axis=1)
    seconds = (np.where(inside & (digits >= 0), digits, 0) * _POW10).sum(axis=1)
    micro_digits = _DIGIT[stamp[:, 14:20]]
    ok &= (micro_digits >= 0).all(axis=1)
    micros = seconds * 1_000_000 + (np.maximum(micro_digits, 0) * _POW10[5::-1]).sum(axis=1)
    ok &= micros < (1 << 53)  # past the year 2255: micros / 1e6 would round twice
    t = micros / 1e6  # exact integer / 1e6: correctly rounded, as float("s.uuuuuu")
    ident = _HEX[windows[hashes + 17][:, :3]].astype(np.int64)
    ok &= (ident >= 0).all(axis=1) & (ident[:, 0] <= 7)
    frame_id = (ident[:, 0] << 8) | (ident[:, 1] << 4) | ident[:, 2]
    direction = (at(nl - 2) == ord(" ")) & ((at(nl - 1) == ord("T")) | (at(nl - 1) == ord("R")))
    end = np.where(direction, nl - 2, nl)
    nibbles = end - hashes - 1
    ok &= (nibbles >= 0) & (nibbles <= 16) & (nibbles % 2 == 0)
    used = np.arange(16)[None, :] < nibbles[:, None]
    hexes = _HEX[windows[hashes + 21][:, :16]]
    ok &= ~(used & (hexes < 0)).any(axis=1)
    hexes = np.where(used & (hexes >= 0), hexes, 0).astype(np.uint8)
    octets = np.ascontiguousarray((hexes[:, 0::2] << 4) | hexes[:, 1::2])
    payload = octets.view("<u8").ravel().astype(np.uint64)
    length = np.clip(nibbles, 0, 16) // 2
    return CandumpLines(
        ok, start.astype(np.int64), nl.astype(np.int64), channel,
        FrameArrays(t, frame_id.astype(np.int64), length.astype(np.int64), payload),
    )  # fmt: skip
