"""``pywinch decode``'s text output for a candump file, clean stretches decoded with numpy.

:class:`FrameDecoder` decodes one frame at a time with cantools and formats it (about 10 µs
a frame). A winch log is millions of lines of a few messages; :class:`BulkTextDecoder` reads
it in blocks of whole lines, parses them with numpy (:func:`pywinch.logs.arrays.candump_lines`)
and, for every frame of a message whose signals are little-endian integers (the
arithmetic of :class:`pywinch.diagnosis.decoder.MessageDecoder`, the same as cantools'),
builds its line with one ``%`` format of the message's template. Everything else — unknown
identifiers, error and remote frames, wrong lengths, multiplexed or float messages, values
outside the DBC range or without their VAL_ name, other formats, lines that are no frame —
goes, in its place, through :meth:`FrameDecoder.record` as before. The text and the summary
are the same, byte for byte, as frame by frame (tested on every kind of line).
"""

from __future__ import annotations

import io
from collections.abc import Generator, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pywinch.decoding import FrameDecoder
from pywinch.logs.arrays import CandumpLines, candump_lines
from pywinch.logs.reader import candump_entry

__all__ = ["BulkTextDecoder", "TextBlock"]

#: Bytes read and decoded at a time (some 16,000 lines of a winch log).
BLOCK_BYTES = 1 << 19


class TextBlock(str):
    """Lines of decoded frames, ready to print (a ``str``; never empty)."""

    __slots__ = ()


@dataclass(frozen=True)
class _Field:
    name: str
    start: int
    length: int
    signed: bool
    kind: str  # "float", "int" (cantools gives an int) or "choice" (a VAL_ name)
    scale: float | int
    offset: float | int
    low: float | None  # DBC range, checked like FrameDecoder (None: not checked)
    high: float | None
    names: npt.NDArray[Any] | None  # VAL_ name by raw value (None where there is none)
    shown: bool  # printed (``--signals``)


@dataclass(frozen=True)
class _Plan:
    """How the frames of one message are decoded and printed in bulk."""

    name: str
    fields: list[_Field]
    template: str  # "%6d  %.6f  CHANNEL  NAME  a=%.3f A  b=%d\n" (empty: nothing shown)


def _fields(decoder: FrameDecoder, message: Any) -> list[_Field] | None:
    """The message's signals for the bulk path, in cantools' decode order; None if a signal
    is not a little-endian integer of at most 52 bits (those frames go to cantools)."""
    if message.is_multiplexed() or message.length > 8 or message.is_container:
        return None
    by_name = {s.name: s for s in message.signals}
    try:
        order = list(message.decode(bytes(message.length), decode_choices=False))
    except Exception:  # cantools raises several types for data it cannot decode
        return None
    if sorted(order) != sorted(by_name):
        return None
    fields = []
    for name in order:
        sig = by_name[name]
        if sig.byte_order != "little_endian" or sig.is_float or sig.length > 52:
            return None
        value = sig.conversion.raw_to_scaled(1, decode_choices=False)
        if value.__class__ not in (int, float):
            return None
        names = None
        kind = "int" if value.__class__ is int else "float"
        if sig.choices:
            keys = [int(k) for k in sig.choices]
            if min(keys) < 0 or max(keys) > 4096:
                return None
            names = np.full(max(keys) + 1, None, dtype=object)
            for k, label in sig.choices.items():
                names[int(k)] = str(label)
            kind = "choice"
        ranged = sig.minimum is not None and sig.maximum is not None
        fields.append(
            _Field(
                name,
                sig.start,
                sig.length,
                bool(sig.is_signed),
                kind,
                int(sig.scale) if kind != "float" else float(sig.scale),
                int(sig.offset) if kind != "float" else float(sig.offset),
                float(sig.minimum) if ranged else None,
                float(sig.maximum) if ranged else None,
                names,
                decoder.signals is None or name in decoder.signals,
            )
        )
    return fields


def _template(decoder: FrameDecoder, name: str, fields: list[_Field], channel: str) -> str:
    """The ``%`` template of a frame line, as :meth:`FrameDecoder.format_text` writes it."""
    parts = []
    for f in fields:
        if not f.shown:
            continue
        unit = decoder.units.get(f.name, "")
        suffix = f" {unit}" if unit else ""
        if f.kind == "float":
            text = decoder.format_value(f.name, 0.0)  # "name=0.000 A": the decimals
            decimals = text.split("=", 1)[1].split(" ", 1)[0].partition(".")[2]
            number = f"%.{len(decimals)}f"
        else:
            number = "%d" if f.kind == "int" else "%s"
        parts.append(f"{_escape(f.name)}={number}{_escape(suffix)}")
    if not parts:
        return ""
    return f"%6d  %.6f  {_escape(channel)}  {_escape(name)}  " + "  ".join(parts) + "\n"


def _escape(text: str) -> str:
    return text.replace("%", "%%")


class BulkTextDecoder:
    """The text lines of ``pywinch decode FILE`` for a candump file, fast where it can be.

    :meth:`items` yields, in the order of the log, :class:`TextBlock` (many frame lines,
    already counted in ``decoder.summary``) and the records of every other line as
    :meth:`FrameDecoder.record` gives them (the caller prints those as before).
    """

    def __init__(self, decoder: FrameDecoder, block_bytes: int = BLOCK_BYTES) -> None:
        self.decoder = decoder
        self.block_bytes = block_bytes
        self._fields: dict[int, list[_Field] | None] = {}
        self._plans: dict[tuple[int, str], _Plan | None] = {}
        self._encoding = io.TextIOWrapper(io.BytesIO()).encoding  # what open() reads with
        self._after_error = False

    def items(self, path: Path) -> Iterator[TextBlock | dict[str, Any]]:
        """Everything ``path`` holds, in order (raises OSError if it cannot be read)."""
        line = 1
        carry = b""
        with path.open("rb") as fh:
            while block := fh.read(self.block_bytes):
                data = carry + block
                cut = data.rfind(b"\n") + 1
                carry = data[cut:]
                if cut:
                    whole = data[:cut]
                    if b"\r" in whole:  # universal newlines: as the text reader splits
                        line = yield from self._slow_text(whole, line)
                    else:
                        line = yield from self._block(whole, line)
        if carry:
            yield from self._slow_text(carry, line)

    def _slow_text(self, raw: bytes, line: int) -> Generator[dict[str, Any], None, int]:
        """Lines the way the text reader sees them, each through FrameDecoder.record."""
        text = raw.decode(self._encoding, errors="replace")
        for piece in io.StringIO(text, newline=None):
            yield from self._slow_line(piece, line)
            line += 1
        return line

    def _slow_line(self, raw: str, line: int) -> Iterator[dict[str, Any]]:
        entry, self._after_error = candump_entry(line, raw, self._after_error)
        if entry is not None:
            rec = self.decoder.record(entry)
            if rec is not None:
                yield rec

    def _block(self, raw: bytes, first: int) -> Generator[TextBlock | dict[str, Any], None, int]:
        """A block of whole lines without ``\\r``: frames in bulk, the rest one by one."""
        parsed = candump_lines(raw)
        n = len(parsed.ok)
        text, good = self._render(parsed, first)
        # Runs of consecutive good lines, in order, with the other lines between them.
        edges = np.flatnonzero(np.diff(np.concatenate(([0], good.view(np.int8), [0]))))
        runs = edges.reshape(-1, 2)
        pos = 0
        summary = self.decoder.summary
        fa = parsed.frames
        for lo, hi in runs.tolist():
            for k in range(pos, lo):
                seg = raw[parsed.start[k] : parsed.end[k]]
                yield from self._slow_line(seg.decode(self._encoding, errors="replace"), first + k)
            ids = fa.frame_id[lo:hi]
            # Counted as FrameDecoder.record counts, messages in the order they first come.
            summary.records += hi - lo
            uniq, where, counts = np.unique(ids, return_index=True, return_counts=True)
            for j in np.argsort(where, kind="stable").tolist():
                plan = self._plans[(int(uniq[j]), parsed.channel.decode())]
                assert plan is not None
                summary.decoded[plan.name] += int(counts[j])
            self._time_seen(fa.time[lo:hi], first + lo)
            self._after_error = False
            chunk = "".join(text[lo:hi].tolist())
            if chunk:
                yield TextBlock(chunk)
            pos = hi
        for k in range(pos, n):
            seg = raw[parsed.start[k] : parsed.end[k]]
            yield from self._slow_line(seg.decode(self._encoding, errors="replace"), first + k)
        return first + n

    def _time_seen(self, t: npt.NDArray[np.float64], first_line: int) -> None:
        """Summary.time_seen for a run of frames."""
        s = self.decoder.summary
        if s.last_time is not None:
            back = t < np.concatenate(([s.last_time], t[:-1]))
        else:
            back = np.concatenate(([False], t[1:] < t[:-1]))
        count = int(back.sum())
        if count:
            s.backwards += count
            room = 20 - len(s.backwards_lines)
            if room > 0:
                s.backwards_lines.extend((np.flatnonzero(back)[:room] + first_line).tolist())
        s.last_time = float(t[-1])

    def _plan(self, frame_id: int, channel: str) -> _Plan | None:
        key = (frame_id, channel)
        if key not in self._plans:
            message = self.decoder._by_id.get((frame_id, False))
            plan = None
            if message is not None:
                if frame_id not in self._fields:
                    self._fields[frame_id] = _fields(self.decoder, message)
                fields = self._fields[frame_id]
                if fields is not None:
                    tpl = _template(self.decoder, message.name, fields, channel)
                    plan = _Plan(message.name, fields, tpl)
            self._plans[key] = plan
        return self._plans[key]

    def _render(
        self, parsed: CandumpLines, first: int
    ) -> tuple[npt.NDArray[Any], npt.NDArray[np.bool_]]:
        """The text of every line the bulk path takes ("" for a frame whose signals are all
        filtered out), and which lines those are."""
        fa = parsed.frames
        n = len(parsed.ok)
        text = np.full(n, "", dtype=object)
        good = np.zeros(n, dtype=np.bool_)
        if not parsed.ok.any():
            return text, good
        channel = parsed.channel.decode()
        ok_ids = fa.frame_id[parsed.ok]
        # (bincount, not np.unique: that imports numpy.ma, 20 ms of start-up)
        for frame_id in np.flatnonzero(np.bincount(ok_ids)).tolist():
            plan = self._plan(frame_id, channel)
            if plan is None:
                continue
            message = self.decoder._by_id[(frame_id, False)]
            rows = np.flatnonzero(parsed.ok & (fa.frame_id == frame_id))
            rows = rows[fa.length[rows] == message.length]
            if not len(rows):
                continue
            columns, fine = self._values(plan, fa.payload[rows])
            rows = rows[fine]
            if not len(rows):
                continue
            good[rows] = True
            if not plan.template:
                continue
            lines = (rows + first).tolist()
            stamps = fa.time[rows].tolist()
            cols = [c[fine] for c in columns]
            values = [c.tolist() for c in cols]
            tpl = plan.template
            text[rows] = [tpl % row for row in zip(lines, stamps, *values, strict=True)]
        return text, good

    def _values(
        self, plan: _Plan, payload: npt.NDArray[np.uint64]
    ) -> tuple[list[npt.NDArray[Any]], npt.NDArray[np.bool_]]:
        """The shown values of every frame, and which frames may take the bulk path (every
        value inside the DBC range, every VAL_ signal with a name)."""
        fine = np.ones(len(payload), dtype=np.bool_)
        columns: list[npt.NDArray[Any]] = []
        for f in plan.fields:
            raw = ((payload >> np.uint64(f.start)) & np.uint64((1 << f.length) - 1)).astype(
                np.int64
            )
            if f.signed:
                raw = np.where(raw >= (1 << (f.length - 1)), raw - (1 << f.length), raw)
            if f.kind == "choice":
                assert f.names is not None
                inside = (raw >= 0) & (raw < len(f.names))
                labels = f.names[np.where(inside, raw, 0)]
                fine &= inside & (labels != None)  # noqa: E711 (elementwise)
                if f.shown:
                    columns.append(labels)
                continue
            if f.kind == "float":
                value: npt.NDArray[Any] = raw.astype(np.float64) * f.scale + f.offset
            else:
                value = raw * int(f.scale) + int(f.offset)
            if f.low is not None and f.high is not None:
                fine &= (value >= f.low) & (value <= f.high)
            if f.shown:
                columns.append(value)
        return columns, fine
