"""The diagnosis service: live on a python-can bus, or offline over a log — one pipeline.

Both paths push frames with their timestamps into the same :class:`Diagnoser` and drive the
same :class:`AlarmManager` with those timestamps as the clock, so a log replayed offline
gives exactly the alarms the live service raised on the same frames.
"""

from __future__ import annotations

import gc
import re
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np
from cantools.database.can import Database

from pywinch.diagnosis.alarms import AlarmEvent, AlarmManager, OutFrame
from pywinch.diagnosis.bulk import FrameArrays
from pywinch.diagnosis.decoder import decode_numbers
from pywinch.diagnosis.design import Calibration, DiagnosisDesign
from pywinch.diagnosis.mapping import BusAdapter
from pywinch.diagnosis.model import WinchModel
from pywinch.diagnosis.pipeline import Diagnoser, WindowResult

__all__ = [
    "DiagnosisSession",
    "Frame",
    "ReplayResult",
    "frames_from_log",
    "replay",
    "replay_arrays",
    "run_live",
    "settle_heap",
]

Frame = tuple[float, int, bytes]

_SENT_KEPT = 4096  # recent gateway frames a session keeps for inspection


@dataclass
class LogProblems:
    """What in a log was not a usable frame."""

    malformed: int = 0
    error_frames: int = 0
    remote: int = 0
    extended_or_fd: int = 0


# candump -L's classical data frame with an 11-bit identifier, optionally with python-can's
# trailing direction: the line every winch log is made of, parsed without building a
# can.Message (the diagnosis needs only time, identifier and data). Anything else goes to
# the full parser of pywinch.logfile.
_FAST = re.compile(
    rb"\((\d+\.\d+)\) \S+ ([0-7][0-9A-Fa-f]{2})#((?:[0-9A-Fa-f]{2}){0,8})(?: [RT])?\s*$"
)


def frames_from_log(path: str | Path, problems: LogProblems | None = None) -> Iterator[Frame]:
    """(timestamp, id, data) of every classical data frame of a candump/ASC/BLF log."""
    from pywinch.logfile import detect_format, read_candump_lines, read_log

    probs = problems if problems is not None else LogProblems()
    p = Path(path)
    if str(path) != "-" and p.suffix.lower() != ".gz" and detect_format(p) == "candump":
        with p.open("rb") as fh:
            for number, line in enumerate(fh, 1):
                m = _FAST.match(line)
                if m is not None:
                    yield (float(m[1]), int(m[2], 16), bytes.fromhex(m[3].decode()))
                    continue
                text = line.decode("utf-8", "replace")
                for entry in read_candump_lines([text], number):
                    frame = _usable(entry.message, entry.timestamp, number, probs)
                    if frame is not None:
                        yield frame
        return
    for k, entry in enumerate(read_log(path)):
        frame = _usable(entry.message, entry.timestamp, k, probs)
        if frame is not None:
            yield frame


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


class DiagnosisSession:
    """Diagnoser + alarm manager; frames in, events and gateway frames out."""

    def __init__(
        self,
        db: Database,
        design: DiagnosisDesign,
        calibration: Calibration,
        model: WinchModel,
        *,
        available: set[str] | None = None,
        record: bool = False,
        time_scale: float = 1.0,
    ) -> None:
        self.db = db
        self.diag = Diagnoser(
            db,
            design,
            calibration,
            model,
            available=available,
            record=record,
            time_scale=time_scale,
        )
        self.alarms = AlarmManager(db, self.diag)
        self.ack_id = db.get_message_by_name("GW_Ack").frame_id
        # The gateway frames handed out by due(), the recent ones kept (a service runs for
        # months: an unbounded list would grow by every status frame) and all counted.
        self.sent: deque[tuple[float, OutFrame]] = deque(maxlen=_SENT_KEPT)
        self.sent_count: Counter[str] = Counter()
        self.now = 0.0
        self.heard_at = time.monotonic()  # when the last frame was pushed (for ``idle``)
        self.adapter: BusAdapter | None = None  # a vendor bus mapped onto the contract

    def push(self, timestamp: float, frame_id: int, data: bytes) -> list[AlarmEvent]:
        """One frame; returns the alarm events it caused."""
        self.heard_at = time.monotonic()
        if self.adapter is not None:
            events: list[AlarmEvent] = []
            for t, fid, d in self.adapter.translate(timestamp, frame_id, data):
                events += self._push(t, fid, d)
            return events
        return self._push(timestamp, frame_id, data)

    def _push(self, timestamp: float, frame_id: int, data: bytes) -> list[AlarmEvent]:
        self.now = max(self.now, timestamp)
        if frame_id == self.ack_id:
            _, before = self.step()  # everything up to the acknowledge counts as acknowledged
            event = self.alarms.handle_ack(timestamp, data)
            return [*before, event] if event else before
        self.diag.push(timestamp, frame_id, data)
        return []

    def step(self, flush: bool = False) -> tuple[list[WindowResult], list[AlarmEvent]]:
        """Run the completed samples; new windows and alarm events."""
        windows = self.diag.process(flush=flush)
        events = self.alarms.update(windows[-1].time if windows else self.now)
        return windows, events

    def idle(self) -> None:
        """Live, nothing received just now: run the frames' clock on by the time since the
        last frame (whatever the timestamps' base: the kernel's clock, a log's), so that
        nodes silent since then count as lost in the status (GW_Status, the monitor)."""
        self.diag.assembler.advance(self.now + (time.monotonic() - self.heard_at))

    def due(self, now: float | None = None) -> list[OutFrame]:
        """Gateway frames due now (the caller sends them, unless listen-only)."""
        t = self.now if now is None else now
        frames = self.alarms.due(t)
        for f in frames:
            self.sent.append((t, f))
            self.sent_count[f.name] += 1
        return frames


@dataclass
class ReplayResult:
    """What a replay found."""

    events: list[AlarmEvent]
    windows: list[WindowResult]
    frames: int
    samples: int
    wall_time: float
    session: DiagnosisSession
    problems: LogProblems = field(default_factory=LogProblems)


def replay_arrays(
    session: DiagnosisSession, fa: FrameArrays, progress: Callable[[float], None] | None = None
) -> ReplayResult | None:
    """The numpy fast path for a clean log held as arrays (bulk.py), or None (``progress``:
    the fraction of the samples run, after each chunk)."""
    from pywinch.diagnosis.bulk import assemble_clean, frame_bytes

    if session.adapter is not None:
        return None  # vendor frames are translated frame by frame
    start = time.perf_counter()
    db = session.db
    diag = session.diag
    ignore = {m.frame_id for m in db.messages if m.name in _PASSIVE}
    status = next((m for m in db.messages if m.name == "Drive_Status"), None)
    if status is not None:
        masses = {diag.model.m_pl}
        for k in np.flatnonzero(fa.frame_id == status.frame_id).tolist():
            try:
                masses.add(decode_numbers(status, frame_bytes(fa, k))["drive_payload_mass"])
            except Exception:  # a malformed status frame: leave it to the frame path
                return None
        if len(masses) > 1:
            return None  # the payload mass changes: the frame path applies it in place
        ignore.add(status.frame_id)
    block = assemble_clean(db, fa, ignore)
    if block is None:
        return None
    inject = next((m for m in db.messages if m.name == "HIL_FaultInject"), None)
    if inject is not None:
        for k in np.flatnonzero(fa.frame_id == inject.frame_id).tolist():
            diag.note_injection(float(fa.time[k]), frame_bytes(fa, k))
    st = diag.assembler.stats
    st.frames += len(fa.time)
    diag.run_block(block, progress=progress)
    events = session.alarms.update(float(block.time[-1]))
    session.now = float(fa.time[-1])
    session.due()
    return ReplayResult(
        events, diag.windows, len(fa.time), st.samples, time.perf_counter() - start, session
    )


def _replay_fast(session: DiagnosisSession, frames: list[Frame]) -> ReplayResult | None:
    from pywinch.diagnosis.bulk import frame_arrays

    return replay_arrays(session, frame_arrays(frames))


# Messages that do not change the diagnosis's state (the fast path may skip them).
_PASSIVE = ("HIL_Command", "HIL_FaultInject", "HIL_PlantStats", "GW_Alarm", "GW_Status")


def replay(
    session: DiagnosisSession,
    frames: Iterable[Frame],
    *,
    progress: Callable[[int], None] | None = None,
    chunk: int = 4096,
    fast: bool = True,
) -> ReplayResult:
    """Feed ``frames`` through the session as the live service would (timestamps = clock).

    A clean log (a list) takes the numpy fast path; the result is the same.
    """
    if fast and isinstance(frames, list) and session.adapter is None:
        result = _replay_fast(session, frames)
        if result is not None:
            return result
    start = time.perf_counter()
    n = 0
    events: list[AlarmEvent] = []
    for t, fid, data in frames:
        events += session.push(t, fid, data)
        n += 1
        if n % chunk == 0:
            events += session.step()[1]
            session.due()
            if progress is not None:
                progress(n)
    events += session.step(flush=True)[1]
    session.due()
    return ReplayResult(
        events,
        session.diag.windows,
        n,
        session.diag.assembler.stats.samples,
        time.perf_counter() - start,
        session,
    )


def settle_heap() -> None:
    """Collect once and freeze what start-up built before the receive loop.

    The modules, the DBC, the design and the filters are some 80,000 long-lived objects; a
    full garbage collection walks all of them (10-25 ms measured), which a 2 ms deadline
    cannot absorb. Frozen, they are never walked again; what the loop allocates is young
    and short-lived and is collected as before.
    """
    gc.collect()
    gc.freeze()


def run_live(
    session: DiagnosisSession,
    bus: can.BusABC,
    *,
    listen_only: bool,
    duration: float | None = None,
    on_event: Callable[[AlarmEvent], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> int:
    """Receive from ``bus`` until stopped; returns the number of frames received."""
    settle_heap()
    n = 0
    t_end = None if duration is None else time.monotonic() + duration
    while True:
        if should_stop is not None and should_stop():
            break
        if t_end is not None and time.monotonic() >= t_end:
            break
        msg = bus.recv(timeout=0.01)
        now = msg.timestamp if msg is not None else time.time()
        usable = msg is not None and not (
            msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id
        )
        if not usable:
            session.idle()
        if msg is not None and usable:
            n += 1
            for ev in session.push(msg.timestamp, msg.arbitration_id, bytes(msg.data)):
                if on_event:
                    on_event(ev)
        _, events = session.step()
        for ev in events:
            if on_event:
                on_event(ev)
        for frame in session.due(max(now, session.now)):
            if not listen_only:
                bus.send(
                    can.Message(
                        arbitration_id=frame.frame_id, data=frame.data, is_extended_id=False
                    )
                )
    return n
