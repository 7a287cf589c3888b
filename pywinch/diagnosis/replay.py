"""The diagnosis offline over a log: the same session as live, frame timestamps as the clock.

:func:`replay_log` is the one entry point for a log file (``pywinch replay``, ``plot``,
tests); :func:`replay` takes frames already read, :func:`replay_arrays` frames as arrays.
All three make the same one choice, in :func:`_clean_block`, before the session is
touched: frames that assemble cleanly (every counter advancing by one, no lost, late or
reordered frame, no payload-mass change, nothing but the winch's own messages; see
:mod:`pywinch.diagnosis.bulk`) run as one block through the numpy fast path; any other
(and every vendor bus mapped onto the contract) goes frame by frame through the session,
exactly as the live service would. Both give the same alarms (tested).

A clean candump -L file is read straight into arrays (:mod:`pywinch.logs.arrays`); any
other log (ASC, BLF, compressed, candump's other formats, malformed lines) is read by the
full parser of :mod:`pywinch.logs.reader`, whole when it is not huge, so that the fast
path may still take its frames.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import numpy as np

from pywinch.contract import Message as Msg
from pywinch.contract import Signal as Sig
from pywinch.diagnosis.alarms import AlarmEvent
from pywinch.diagnosis.assembly import AssemblerStats, Block
from pywinch.diagnosis.bulk import assemble_clean
from pywinch.diagnosis.config import SessionFiles, build_session
from pywinch.diagnosis.decoder import decode_numbers
from pywinch.diagnosis.isolation import Isolation
from pywinch.diagnosis.pipeline import WindowResult
from pywinch.diagnosis.session import DiagnosisSession, Frame
from pywinch.errors import UsageError
from pywinch.logs.arrays import FrameArrays, candump_arrays, frame_arrays, frame_bytes
from pywinch.logs.reader import check_log_path, detect_format

__all__ = [
    "LogProblems",
    "ReplayProgress",
    "ReplayResult",
    "frames_from_log",
    "replay",
    "replay_arrays",
    "replay_log",
]

#: Progress of a replay: ``progress(fraction, what)``, the fraction of the whole replay
#: done (it starts over once if the fast path gives up) and what is being done.
ReplayProgress = Callable[[float, str], None]

# Timestamps above this are the wall clock (candump on a live bus), below plant time.
_WALL_CLOCK = 1e8
# Logs up to this size are read whole (the fast path may still take their frames); larger
# ones are diagnosed as they are read.
_READ_WHOLE_BYTES = 200_000_000
_CANDUMP_LINE_BYTES = 33.0  # a candump -L line, to estimate a log's frames from its size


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


def _backwards_in(fa: FrameArrays) -> LogProblems:
    """The backward time jumps of a clean candump file read into arrays (frame k is on
    line k + 1: the array reader takes only files of frame lines, no blank line)."""
    probs = LogProblems()
    jumps = np.flatnonzero(np.diff(fa.time) < 0)
    probs.backwards = len(jumps)
    probs.backwards_lines = (jumps[:20] + 2).tolist()
    return probs


def frames_from_log(path: str | Path, problems: LogProblems | None = None) -> Iterator[Frame]:
    """(timestamp, id, data) of every classical data frame of a candump/ASC/BLF log."""
    from pywinch.logs.reader import CANDUMP_FRAME_BYTES_RE, read_candump_lines, read_log

    probs = problems if problems is not None else LogProblems()
    p = Path(path)
    if str(path) != "-" and p.suffix.lower() != ".gz" and detect_format(p) == "candump":
        with p.open("rb") as fh:
            for number, line in enumerate(fh, 1):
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
        return
    for k, entry in enumerate(read_log(path)):
        frame = _usable(entry.message, entry.timestamp, k, probs)
        if frame is not None:
            if entry.timestamp is not None:
                probs.time_seen(entry.line, frame[0])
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


@dataclass
class ReplayResult:
    """What a replay found.

    ``log_start`` is the timestamp of the first frame diagnosed; ``time_offset`` is what
    :meth:`plant_time` subtracts from the log's timestamps: ``log_start`` for a wall-clock
    log (candump on a live bus), 0 for a log that carries plant time (simulated).
    ``time_scale`` is the session's (a time-scaled virtual winch's plant seconds per
    second of the log). ``wall_time`` is the time the replay took (from a file: reading
    it included). ``fast`` tells which path ran: the numpy block or frame by frame.
    """

    events: list[AlarmEvent]
    windows: list[WindowResult]
    frames: int
    samples: int
    wall_time: float
    session: DiagnosisSession
    problems: LogProblems = field(default_factory=LogProblems)
    log_start: float | None = None
    time_offset: float = 0.0
    time_scale: float = 1.0
    fast: bool = False

    def plant_time(self, t: float) -> float:
        """A log timestamp as plant seconds: from the log's first frame for a wall-clock
        log (stretched by the time scale), unchanged for a log in plant time."""
        if not self.time_offset:
            return t
        return (t - self.time_offset) * self.time_scale

    @property
    def stats(self) -> AssemblerStats:
        """Frames and samples counted by the assembly (lost, invalid, late frames)."""
        return self.session.diag.assembler.stats

    @property
    def sample_time(self) -> float:
        """Seconds of plant time per sample."""
        return self.session.diag.assembler.dt

    @property
    def injections(self) -> list[tuple[float, dict[str, float | str]]]:
        """The fault injections (HIL_FaultInject frames) found in the log: (time, signals)."""
        return self.session.diag.injections

    @property
    def residuals(self) -> list[str]:
        """The residuals computed (those of the design the measurements allow)."""
        return list(self.session.diag.residuals)

    def isolation(self) -> Isolation:
        """The isolation at the end of the log."""
        return self.session.diag.isolation()

    def residual_summary(self, r: str) -> dict[str, Any]:
        """Residual ``r`` over the log: when it fired (plant time), its largest window mean
        in healthy standard deviations and CUSUM against its threshold, the faults it sees."""
        diag = self.session.diag
        cal = diag.calibration.residuals[r]
        zs = [abs(w.features[r]) for w in self.windows if r in w.features]
        cs = [w.cusum[r] for w in self.windows if r in w.cusum]
        fired = next((d.time for d in diag.detections if d.residual == r), None)
        return {
            "residual": r,
            "fired_at": self.plant_time(fired) if fired is not None else None,
            "max_abs_z": max(zs) if zs else 0.0,
            "max_cusum_ratio": (max(cs) / cal.threshold) if cs else 0.0,
            "faults": sorted(diag.design.signatures[r], key=lambda f: int(f[1:])),
        }

    def summary(self) -> dict[str, Any]:
        """Counts and the final isolation, as one record (``pywinch replay --json``)."""
        iso = self.isolation()
        st = self.stats
        return {
            "type": "summary",
            "frames": self.frames,
            "samples": self.samples,
            "alarms": sum(1 for e in self.events if e.kind == "raised"),
            "isolation": iso.outcome_name,
            "candidates": list(iso.candidates),
            **iso.ranking_record(),
            "frames_lost": st.lost,
            "frames_invalid": st.invalid,
            "malformed_lines": self.problems.malformed,
            "time_backwards": self.problems.backwards,
            "time_backwards_lines": self.problems.backwards_lines,
            "log_start": self.log_start or 0.0,
            "time_offset": self.time_offset,
            "acks": self.session.alarms.acks.as_dict(),
        }


def _result(
    session: DiagnosisSession, events: list[AlarmEvent], frames: int, started: float, fast: bool
) -> ReplayResult:
    start = session.first_time
    offset = start if start is not None and start > _WALL_CLOCK else 0.0
    return ReplayResult(
        events,
        session.diag.windows,
        frames,
        session.diag.assembler.stats.samples,
        time.perf_counter() - started,
        session,
        log_start=start,
        time_offset=offset,
        time_scale=session.time_scale,
        fast=fast,
    )


# Messages that do not change the diagnosis's state (the fast path may skip them).
_PASSIVE = (
    *(Msg.HIL_COMMAND, Msg.HIL_FAULT_INJECT, Msg.HIL_PLANT_STATS),
    *(Msg.GW_ALARM, Msg.GW_DIAGNOSIS, Msg.GW_STATUS, Msg.GW_INTEGRITY),
)


def _clean_block(session: DiagnosisSession, fa: FrameArrays) -> Block | None:
    """THE strategy choice: the samples of ``fa`` as one block if the fast path can take
    them (the same samples the frame-by-frame path would build), else None. Reads the
    session's configuration only; changes nothing."""
    if session.adapter is not None:
        return None  # vendor frames are translated frame by frame
    db = session.db
    ignore = {m.frame_id for m in db.messages if m.name in _PASSIVE}
    status = next((m for m in db.messages if m.name == Msg.DRIVE_STATUS), None)
    if status is not None:
        masses = {session.diag.model.m_pl}
        for k in np.flatnonzero(fa.frame_id == status.frame_id).tolist():
            try:
                masses.add(decode_numbers(status, frame_bytes(fa, k))[Sig.drive_payload_mass])
            except Exception:  # a malformed status frame: leave it to the frame path
                return None
        if len(masses) > 1:
            return None  # the payload mass changes: the frame path applies it in place
        ignore.add(status.frame_id)
    return assemble_clean(db, fa, ignore, session.diag.integrity.gap)


def _run_block(
    session: DiagnosisSession,
    fa: FrameArrays,
    block: Block,
    progress: Callable[[float], None] | None,
    started: float,
) -> ReplayResult:
    """The fast path: ``block`` (of ``fa``, from :func:`_clean_block`) through the session."""
    diag = session.diag
    inject = next((m for m in session.db.messages if m.name == Msg.HIL_FAULT_INJECT), None)
    if inject is not None:
        for k in np.flatnonzero(fa.frame_id == inject.frame_id).tolist():
            diag.note_injection(float(fa.time[k]), frame_bytes(fa, k))
    diag.assembler.stats.frames += len(fa.time)
    if session.first_time is None:
        session.first_time = float(fa.time[0])
    diag.run_block(block, progress=progress)
    events = session.update(float(block.time[-1]))
    session.now = float(fa.time[-1])
    session.due()
    return _result(session, events, len(fa.time), started, fast=True)


def _run_frames(
    session: DiagnosisSession,
    frames: Iterable[Frame],
    progress: Callable[[int], None] | None,
    chunk: int,
    started: float,
) -> ReplayResult:
    """Frame by frame, as the live service: pushed, and run every ``chunk`` frames."""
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
    return _result(session, events, n, started, fast=False)


def replay_arrays(
    session: DiagnosisSession, fa: FrameArrays, progress: Callable[[float], None] | None = None
) -> ReplayResult | None:
    """The numpy fast path for a clean log held as arrays, or None, the session untouched,
    if the fast path cannot take it (``progress``: the fraction of the samples run, after
    each chunk)."""
    started = time.perf_counter()
    block = _clean_block(session, fa)
    if block is None:
        return None
    return _run_block(session, fa, block, progress, started)


def replay(
    session: DiagnosisSession,
    frames: Iterable[Frame],
    *,
    progress: Callable[[int], None] | None = None,
    chunk: int = 4096,
    fast: bool = True,
) -> ReplayResult:
    """Feed ``frames`` through the session as the live service would (timestamps = clock).

    Frames given as a list take the numpy fast path when they are clean (``fast``); the
    result is the same. ``progress`` gets the count of frames pushed, every ``chunk``.
    """
    started = time.perf_counter()
    if fast and isinstance(frames, list) and frames:
        fa = frame_arrays(frames)
        block = _clean_block(session, fa)
        if block is not None:
            return _run_block(session, fa, block, None, started)
    return _run_frames(session, frames, progress, chunk, started)


def _counted(frames: Iterable[Frame], tick: Callable[[int], None]) -> Iterator[Frame]:
    """``frames``, calling ``tick`` with the count every 4096 frames."""
    for n, frame in enumerate(frames, 1):
        if n % 4096 == 0:
            tick(n)
        yield frame


class _Steps:
    """Where the steps of a file's replay sit in its progress: reading the log the first
    40 %, the diagnosis the rest; a log diagnosed as it is read, by the frames read of the
    frames its size suggests."""

    def __init__(self, progress: ReplayProgress | None, size: int) -> None:
        self.show = progress
        self.approx_frames = max(1.0, size / _CANDUMP_LINE_BYTES)

    def _say(self, fraction: float, what: str) -> None:
        if self.show is not None:
            self.show(fraction, what)

    def reading_file(self, fraction: float) -> None:
        """A clean candump file read into arrays, by the fraction of its bytes."""
        self._say(0.4 * fraction, "reading the log")

    def running(self, fraction: float) -> None:
        """The fast path, by the fraction of the samples run."""
        self._say(0.4 + 0.6 * fraction, "diagnosis")

    def reading(self, n: int) -> None:
        """Frames read by the full parser into memory."""
        self._say(0.4 * n / self.approx_frames, f"reading: {n} frames")

    def diagnosing(self, total: int) -> Callable[[int], None]:
        """Frames diagnosed, of ``total`` read."""
        return lambda n: self._say(0.4 + 0.6 * n / max(1, total), f"diagnosis: {n} frames")

    def streaming(self, n: int) -> None:
        """Frames read and diagnosed (a huge log)."""
        self._say(n / self.approx_frames, f"{n} frames")

    def done(self) -> None:
        self._say(1.0, "done")


def _replay_file(
    session: DiagnosisSession, path: Path, progress: ReplayProgress | None
) -> ReplayResult:
    started = time.perf_counter()
    size = path.stat().st_size
    steps = _Steps(progress, size)
    # A clean candump -L file straight into arrays; the session is untouched until the
    # fast path is chosen.
    fa = None
    if (
        session.adapter is None
        and path.suffix.lower() != ".gz"
        and detect_format(path) == "candump"
    ):
        fa = candump_arrays(path, steps.reading_file)
    block = _clean_block(session, fa) if fa is not None else None
    if fa is not None and block is not None:
        result = _run_block(session, fa, block, steps.running, started)
        result.problems = _backwards_in(fa)
        return result
    # Any other log through the full parser (its progress starts over): read whole, when
    # it is not huge, so that the fast path may still take its frames.
    problems = LogProblems()
    frames = frames_from_log(path, problems)
    if size < _READ_WHOLE_BYTES:
        whole = list(_counted(frames, steps.reading))
        fa = frame_arrays(whole) if whole and session.adapter is None else None
        block = _clean_block(session, fa) if fa is not None else None
        if fa is not None and block is not None:
            result = _run_block(session, fa, block, None, started)  # quick: then "done"
        else:
            result = _run_frames(session, whole, steps.diagnosing(len(whole)), 4096, started)
    else:
        result = _run_frames(session, frames, steps.streaming, 4096, started)
    steps.done()
    result.problems = problems
    return result


def replay_log(
    path: str | Path, files: SessionFiles, *, progress: ReplayProgress | None = None
) -> ReplayResult:
    """Replay the log file ``path`` through a session built from ``files`` (recording its
    windows, for the timeline and plots): the one entry point of ``pywinch replay`` and
    ``plot``. A :class:`~pywinch.errors.UsageError` names what is wrong with the options,
    the files or the log (including a log without winch sensor frames)."""
    if not getattr(files, "time_scale", 1.0) > 0:
        raise UsageError("--time-scale must be > 0")
    session, _ = build_session(files, record=True)
    log = check_log_path(path)
    try:
        result = _replay_file(session, log, progress)
    except OSError as exc:
        raise UsageError(f"{path}: {exc.strerror or exc}") from None
    if result.samples == 0:
        raise UsageError(f"{path}: no winch sensor frames in this log")
    return result
