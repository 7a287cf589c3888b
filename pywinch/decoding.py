"""Decoding CAN log records with the DBC, keeping everything a technician needs to see.

:class:`FrameDecoder` turns each :class:`~pywinch.logs.reader.LogEntry` into a record: a
decoded frame (cantools' decode, choices by name, units), or what the DBC does not explain
(unknown identifiers, error frames with their classes, wrong lengths, remote requests, data
cantools cannot decode, lines that are no frame at all). :class:`Summary` counts them all.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from cantools.database.can import Database, Message
from cantools.database.namedsignalvalue import NamedSignalValue

from pywinch.canerror import CAN_ERR_FLAG, describe_error_frame
from pywinch.errors import UsageError
from pywinch.logs.reader import LogEntry

__all__ = ["FrameDecoder", "Summary"]

_NUMBERS = (int, float)


@dataclass
class Summary:
    """Counts of everything a log contained."""

    records: int = 0
    decoded: Counter[str] = field(default_factory=Counter)
    unknown: Counter[str] = field(default_factory=Counter)
    errors: Counter[str] = field(default_factory=Counter)
    error_frames: int = 0
    wrong_length: Counter[str] = field(default_factory=Counter)
    remote: Counter[str] = field(default_factory=Counter)
    undecodable: Counter[str] = field(default_factory=Counter)
    out_of_range: Counter[str] = field(default_factory=Counter)
    malformed: int = 0
    malformed_lines: list[int] = field(default_factory=list)
    backwards: int = 0  # frames whose timestamp is before the previous frame's
    backwards_lines: list[int] = field(default_factory=list)  # the first 20 of them
    last_time: float | None = None

    @property
    def frames(self) -> int:
        """Records that are frames (any kind), not malformed lines."""
        return self.records - self.malformed

    def time_seen(self, line: int, timestamp: float | None) -> None:
        """Count ``timestamp`` (of the frame at ``line``) if it goes back in time."""
        if timestamp is None:
            return
        if self.last_time is not None and timestamp < self.last_time:
            self.backwards += 1
            if len(self.backwards_lines) < 20:
                self.backwards_lines.append(line)
        self.last_time = timestamp

    def as_record(self) -> dict[str, Any]:
        """The summary as one JSON-able record."""
        return {
            "type": "summary",
            "records": self.records,
            "frames": self.records - self.malformed,
            "decoded": dict(self.decoded),
            "unknown_id": dict(self.unknown),
            "error_frames": self.error_frames,
            "error_classes": dict(self.errors),
            "wrong_length": dict(self.wrong_length),
            "remote": dict(self.remote),
            "undecodable": dict(self.undecodable),
            "out_of_range": dict(self.out_of_range),
            "malformed": self.malformed,
            "malformed_lines": self.malformed_lines,
            "time_backwards": self.backwards,
            "time_backwards_lines": self.backwards_lines,
        }

    def lines(self) -> list[str]:
        """The summary as a few readable lines."""

        def top(counter: Counter[str]) -> str:
            return ", ".join(f"{key} x{n}" for key, n in counter.most_common())

        out = [
            f"{self.records} records: {self.decoded.total()} decoded, "
            f"{self.unknown.total()} unknown id, {self.error_frames} error frames, "
            f"{self.wrong_length.total()} wrong length, {self.remote.total()} remote, "
            f"{self.undecodable.total()} undecodable, {self.malformed} malformed lines"
        ]
        for title, counter in (
            ("decoded", self.decoded),
            ("unknown ids", self.unknown),
            ("error classes", self.errors),
            ("wrong length", self.wrong_length),
            ("remote requests", self.remote),
            ("undecodable", self.undecodable),
            ("outside the DBC range", self.out_of_range),
        ):
            if counter:
                out.append(f"  {title}: {top(counter)}")
        if self.malformed:
            shown = ", ".join(str(n) for n in self.malformed_lines)
            more = " …" if self.malformed > len(self.malformed_lines) else ""
            out.append(f"  malformed at lines: {shown}{more}")
        if self.backwards:
            shown = ", ".join(str(n) for n in self.backwards_lines)
            more = " …" if self.backwards > len(self.backwards_lines) else ""
            out.append(
                f"  time goes backwards ({self.backwards} frames earlier than the one "
                f"before) at lines: {shown}{more}"
            )
        return out


def _decimals(scale: float) -> int:
    if scale >= 1 or scale <= 0:
        return 0
    return max(0, math.ceil(-math.log10(scale) - 1e-9))


class FrameDecoder:
    """Classifies log records and decodes DBC frames with cantools.

    ``signals`` limits the decoded signals shown (``None``: all); frames carrying none of
    them are counted but yield no record.
    """

    def __init__(self, db: Database, signals: list[str] | None = None) -> None:
        self.db = db
        self.summary = Summary()
        self._by_id: dict[tuple[int, bool], Message] = {
            (m.frame_id, bool(m.is_extended_frame)): m for m in db.messages
        }
        self.units: dict[str, str] = {}
        self._formats: dict[str, str] = {}  # "i_a={:.3f} A": floats at the DBC resolution
        self._plain_formats: dict[str, str] = {}  # "i_a={} A": integers and choice names
        # Numeric signals whose DBC [min|max] the raw encoding can exceed, per message.
        self._ranges: dict[str, list[tuple[str, float, float]]] = {}
        for message in db.messages:
            self._ranges[message.name] = [
                (sig.name, float(sig.minimum), float(sig.maximum))
                for sig in message.signals
                if sig.minimum is not None and sig.maximum is not None
            ]
            for sig in message.signals:
                unit = sig.unit or ""
                self.units[sig.name] = unit
                suffix = f" {unit}" if unit else ""
                number = "{:.7g}" if sig.is_float else f"{{:.{_decimals(float(sig.scale))}f}}"
                self._formats[sig.name] = f"{sig.name}={number}{suffix}"
                self._plain_formats[sig.name] = f"{sig.name}={{}}{suffix}"
        if signals is not None:
            unknown = [s for s in signals if s not in self.units]
            if unknown:
                raise UsageError(
                    f"--signals: {', '.join(unknown)} not in the DBC (signals are e.g. "
                    f"{', '.join(list(self.units)[3:7])})"
                )
        self.signals = signals
        self._selected = set(signals) if signals is not None else None

    def record(self, entry: LogEntry) -> dict[str, Any] | None:
        """The output record of one log entry (``None`` when filtered out)."""
        s = self.summary
        s.records += 1
        base: dict[str, Any] = {"line": entry.line, "time": entry.timestamp}
        msg = entry.message
        if msg is None:
            s.malformed += 1
            if len(s.malformed_lines) < 20:
                s.malformed_lines.append(entry.line)
            return {"type": "malformed", **base, "reason": entry.problem, "text": entry.text}
        s.time_seen(entry.line, entry.timestamp)
        base["channel"] = msg.channel
        data = bytes(msg.data)
        if msg.is_error_frame:
            info = describe_error_frame(msg.arbitration_id, data)
            s.error_frames += 1
            s.errors.update(info.classes or ("unspecified",))
            return {
                "type": "error_frame",
                **base,
                "id": f"{CAN_ERR_FLAG | info.class_mask:08X}",
                "classes": list(info.classes),
                "details": list(info.details),
                "data": data.hex().upper(),
            }
        ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
        message = self._by_id.get((msg.arbitration_id, bool(msg.is_extended_id)))
        if msg.is_remote_frame:
            name = message.name if message is not None else ident
            s.remote[name] += 1
            return {"type": "remote", **base, "id": ident, "message": name, "dlc": msg.dlc}
        extra: dict[str, Any] = {"fd": True} if msg.is_fd else {}
        if message is None:
            s.unknown[ident] += 1
            return {"type": "unknown_id", **base, "id": ident, "data": data.hex().upper(), **extra}
        if len(data) != message.length:
            s.wrong_length[message.name] += 1
            return {
                "type": "wrong_length",
                **base,
                "id": ident,
                "message": message.name,
                "length": len(data),
                "expected": message.length,
                "data": data.hex().upper(),
                **extra,
            }
        try:
            decoded = message.decode(data, decode_choices=True, scaling=True)
        except Exception as exc:  # cantools raises DecodeError and others on bad data
            s.undecodable[message.name] += 1
            return {
                "type": "undecodable",
                **base,
                "id": ident,
                "message": message.name,
                "data": data.hex().upper(),
                "reason": str(exc),
                **extra,
            }
        s.decoded[message.name] += 1
        outside = []
        for name, lo, hi in self._ranges[message.name]:
            value = decoded.get(name)  # type: ignore[union-attr]
            if value.__class__ in _NUMBERS and not lo <= value <= hi:
                outside.append(name)
        if outside:
            s.out_of_range.update(f"{message.name}.{name}" for name in outside)
        signals = {
            k: (str(v) if isinstance(v, NamedSignalValue) else v)
            for k, v in decoded.items()  # type: ignore[union-attr]
            if self._selected is None or k in self._selected
        }
        if not signals:
            return None
        if outside:
            extra["out_of_range"] = outside
        return {"type": "frame", **base, "id": ident, "message": message.name,
                "signals": signals, **extra}  # fmt: skip

    def format_value(self, name: str, value: float | int | str) -> str:
        """A signal value with its unit, at the DBC's resolution."""
        if value.__class__ is float:
            return self._formats.get(name, name + "={}").format(value)
        return self._plain_formats.get(name, name + "={}").format(value)

    def format_text(self, rec: dict[str, Any]) -> str:
        """One readable line for a record."""
        t = rec.get("time")
        head = f"{rec['line']:>6}  {t:.6f}" if t is not None else f"{rec['line']:>6}  -"
        kind = rec["type"]
        if kind == "malformed":
            return f"{head}  MALFORMED ({rec['reason']}): {rec['text']!r}"
        head += f"  {rec['channel']}"
        fd = " (FD)" if rec.get("fd") else ""
        if kind == "frame":
            outside = rec.get("out_of_range", ())
            values = "  ".join(
                self.format_value(k, v) + (" (OUT OF RANGE)" if k in outside else "")
                for k, v in rec["signals"].items()
            )
            return f"{head}  {rec['message']}{fd}  {values}"
        if kind == "error_frame":
            details = f" ({', '.join(rec['details'])})" if rec["details"] else ""
            classes = ", ".join(rec["classes"]) or "unspecified"
            return f"{head}  ERROR FRAME {rec['id']}: {classes}{details}"
        if kind == "unknown_id":
            return f"{head}  UNKNOWN ID {rec['id']}{fd}  [{len(rec['data']) // 2}] {rec['data']}"
        if kind == "wrong_length":
            return (
                f"{head}  WRONG LENGTH {rec['message']} ({rec['id']}){fd}: {rec['length']} "
                f"bytes, the DBC defines {rec['expected']}  {rec['data']}"
            )
        if kind == "remote":
            return f"{head}  REMOTE REQUEST {rec['message']} ({rec['id']}) dlc {rec['dlc']}"
        return f"{head}  UNDECODABLE {rec['message']} ({rec['id']}): {rec['reason']}"
