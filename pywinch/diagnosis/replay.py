"""The diagnosis offline over a log: the same session as live, frame timestamps as the clock.

:func:`replay_log` is the one entry point for a log file (``pywinch replay``, ``plot``,
tests); :func:`replay` takes frames already read, :func:`replay_arrays` frames as arrays.
All three make the same one choice, in :func:`_clean_block`, before the session is
touched: frames that assemble cleanly (every counter advancing by one, no lost, late or
reordered frame, no payload-mass change, nothing but the winch's own messages; see
:mod:`pywinch.diagnosis.bulk`) run as one block through the numpy fast path; any other
(and every vendor bus mapped onto the contract) goes frame by frame through the session,
exactly as the live service would. Both give the same alarms (tested).

A log file is streamed (:func:`replay_log`): read a piece at a time (a candump -L file
straight into arrays, :func:`pywinch.logs.arrays.candump_chunks`, the lines numpy cannot
take by the full parser; ASC, BLF and compressed logs by python-can's readers and
:mod:`pywinch.logs.reader`) and run through the fast path piece by piece
(:class:`~pywinch.diagnosis.bulk.CleanStream` carries the assembly's state across pieces,
the session the filters', CUSUMs' and isolation's), so memory stays constant in the log's
length. The first piece that shows the log is not clean sends the whole log frame by frame
from its start, on a new session. The whole-log forms (:func:`replay`, :func:`replay_arrays`)
stay for frames already in memory (``pywinch campaign``'s simulated runs, tests).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from cantools.database.can import Message

from pywinch.contract import Message as Msg
from pywinch.contract import Signal as Sig
from pywinch.diagnosis.alarms import AlarmEvent
from pywinch.diagnosis.assembly import AssemblerStats, Block
from pywinch.diagnosis.bulk import CleanStream, assemble_clean
from pywinch.diagnosis.config import SessionFiles, build_session
from pywinch.diagnosis.decoder import decode_numbers
from pywinch.diagnosis.isolation import Isolation
from pywinch.diagnosis.logframes import LogProblems, candump_frames, frames_from_log, lines_of
from pywinch.diagnosis.pipeline import WindowResult
from pywinch.diagnosis.session import DiagnosisSession, Frame
from pywinch.errors import UsageError
from pywinch.logs.arrays import READ_CHUNK, FrameArrays, candump_chunks, frame_arrays, frame_bytes
from pywinch.logs.reader import check_log_path, detect_format

__all__ = [
    "LogProblems",
    "ReplayProgress",
    "ReplayResult",
    "WindowMaxima",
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
_CANDUMP_LINE_BYTES = 33.0  # a candump -L line, to estimate a log's frames from its size


class WindowMaxima:
    """Every residual's largest |standardised window mean| and CUSUM over the windows run
    (a :class:`~pywinch.diagnosis.pipeline.Diagnoser`'s ``window_sink``): the replay's
    residual summary in constant memory, without keeping the windows. The same values as
    ``max()`` over the kept windows (the first of equal ones, as ``max`` keeps)."""

    def __init__(self) -> None:
        self.z: dict[str, float] = {}
        self.cusum: dict[str, float] = {}

    def __call__(self, windows: list[WindowResult]) -> None:
        z, cusum = self.z, self.cusum
        for w in windows:
            for r, v in w.features.items():
                a = abs(v)
                if r not in z or a > z[r]:
                    z[r] = a
            for r, v in w.cusum.items():
                if r not in cusum or v > cusum[r]:
                    cusum[r] = v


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
    maxima: WindowMaxima | None = None  # the windows' summary, when they are not kept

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
        if self.maxima is not None:
            z, c = self.maxima.z.get(r), self.maxima.cusum.get(r)
        else:
            zs = [abs(w.features[r]) for w in self.windows if r in w.features]
            cs = [w.cusum[r] for w in self.windows if r in w.cusum]
            z, c = (max(zs) if zs else None), (max(cs) if cs else None)
        fired = next((d.time for d in diag.detections if d.residual == r), None)
        return {
            "residual": r,
            "fired_at": self.plant_time(fired) if fired is not None else None,
            "max_abs_z": z if z is not None else 0.0,
            "max_cusum_ratio": (c / cal.threshold) if c is not None else 0.0,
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
    sink = session.diag.window_sink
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
        maxima=sink if isinstance(sink, WindowMaxima) else None,
    )


# Messages that do not change the diagnosis's state (the fast path may skip them).
_PASSIVE = (
    *(Msg.HIL_COMMAND, Msg.HIL_FAULT_INJECT, Msg.HIL_PLANT_STATS),
    *(Msg.GW_ALARM, Msg.GW_DIAGNOSIS, Msg.GW_STATUS, Msg.GW_INTEGRITY),
)


def _message(session: DiagnosisSession, name: str) -> Message | None:
    return next((m for m in session.db.messages if m.name == name), None)


def _ignored(session: DiagnosisSession) -> set[int]:
    """The identifiers the fast path may skip: the passive messages and, when its payload
    mass stays the model's, Drive_Status."""
    ignore = {m.frame_id for m in session.db.messages if m.name in _PASSIVE}
    status = _message(session, Msg.DRIVE_STATUS)
    if status is not None:
        ignore.add(status.frame_id)
    return ignore


def _mass_unchanged(session: DiagnosisSession, fa: FrameArrays) -> bool:
    """Every Drive_Status frame of ``fa`` reports the model's payload mass (False: the mass
    changes, or a status frame is malformed: the frame path applies or ignores it)."""
    status = _message(session, Msg.DRIVE_STATUS)
    if status is None:
        return True
    masses = {session.diag.model.m_pl}
    for k in np.flatnonzero(fa.frame_id == status.frame_id).tolist():
        try:
            masses.add(decode_numbers(status, frame_bytes(fa, k))[Sig.drive_payload_mass])
        except Exception:  # a malformed status frame: leave it to the frame path
            return False
    return len(masses) == 1


def _note_injections(session: DiagnosisSession, fa: FrameArrays) -> None:
    inject = _message(session, Msg.HIL_FAULT_INJECT)
    if inject is not None:
        for k in np.flatnonzero(fa.frame_id == inject.frame_id).tolist():
            session.diag.note_injection(float(fa.time[k]), frame_bytes(fa, k))


def _clean_block(session: DiagnosisSession, fa: FrameArrays) -> Block | None:
    """THE strategy choice: the samples of ``fa`` as one block if the fast path can take
    them (the same samples the frame-by-frame path would build), else None. Reads the
    session's configuration only; changes nothing. (:func:`_run_stream` makes the same
    choice chunk by chunk.)"""
    if session.adapter is not None:
        return None  # vendor frames are translated frame by frame
    if not _mass_unchanged(session, fa):
        return None  # the payload mass changes: the frame path applies it in place
    return assemble_clean(session.db, fa, _ignored(session), session.diag.integrity.gap)


def _run_block(
    session: DiagnosisSession,
    fa: FrameArrays,
    block: Block,
    progress: Callable[[float], None] | None,
    started: float,
) -> ReplayResult:
    """The fast path: ``block`` (of ``fa``, from :func:`_clean_block`) through the session."""
    diag = session.diag
    _note_injections(session, fa)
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


def _run_stream(
    session: DiagnosisSession, chunks: Iterable[FrameArrays], started: float
) -> ReplayResult | None:
    """The fast path over a log read piece by piece (any piece sizes give the same result
    as :func:`_run_block` on the whole log: tested), in constant memory; None as soon as a
    piece shows the log is not clean (the session is then spent: replay frame by frame)."""
    diag = session.diag
    stream = CleanStream(session.db, _ignored(session), diag.integrity.gap)
    frames = 0
    last_frame = last_sample = 0.0

    def run(block: Block | None) -> None:
        nonlocal last_sample
        if block is not None:
            diag.run_block(block)
            last_sample = float(block.time[-1])

    for fa in chunks:
        if not len(fa.time):
            continue
        if not _mass_unchanged(session, fa):
            return None
        block = stream.push(fa)
        if not stream.clean:
            return None
        _note_injections(session, fa)
        diag.assembler.stats.frames += len(fa.time)
        frames += len(fa.time)
        if session.first_time is None:
            session.first_time = float(fa.time[0])
        last_frame = float(fa.time[-1])
        run(block)
    block = stream.finish()
    if not stream.clean:
        return None
    run(block)
    events = session.update(last_sample)
    session.now = last_frame
    session.due()
    return _result(session, events, frames, started, fast=True)


class _Steps:
    """A file's replay's progress: the fast path by the bytes (a candump file) or frames
    read, diagnosed as they are read; frame by frame (starting over, when the fast path
    gave up), by the frames read of the frames the file's size suggests."""

    def __init__(self, progress: ReplayProgress | None, size: int) -> None:
        self.show = progress
        self.size = max(1, size)
        self.approx_frames = max(1.0, size / _CANDUMP_LINE_BYTES)

    def _say(self, fraction: float, what: str) -> None:
        if self.show is not None:
            self.show(min(1.0, fraction), what)

    def fast_bytes(self, done: int) -> None:
        """A candump file on the fast path, by its bytes read."""
        self._say(done / self.size, "diagnosis (fast path)")

    def fast_frames(self, n: int) -> None:
        """Any other log on the fast path, by its frames read."""
        self._say(n / self.approx_frames, f"diagnosis (fast path): {n} frames")

    def frames(self, n: int) -> None:
        """Frame by frame, by the frames read and diagnosed."""
        self._say(n / self.approx_frames, f"frame by frame: {n} frames")

    def done(self) -> None:
        self._say(1.0, "done")


def _log_chunks(
    path: Path, problems: LogProblems, steps: _Steps, chunk: int = READ_CHUNK
) -> Iterator[FrameArrays]:
    """The frames of a log as arrays, piece by piece (memory: a piece's): a candump file
    ``chunk`` bytes at a time (numpy where the lines are clean, the full parser for the
    pieces that are not), any other log (compressed, ASC, BLF: python-can's readers) by
    the full parser, some ``chunk / 32`` frames at a time. ``problems``: what in the log
    was not a usable frame, as :func:`frames_from_log` counts it."""
    if path.suffix.lower() != ".gz" and detect_format(path) == "candump":

        def lines(data: bytes, first: int) -> FrameArrays:
            return frame_arrays(list(candump_frames(lines_of(data), first, problems)))

        def parsed(fa: FrameArrays, first: int) -> None:
            problems.times_seen(first, fa.time)

        for fa, done in candump_chunks(path, lines, chunk, parsed=parsed):
            steps.fast_bytes(done)
            yield fa
        return
    frames = frames_from_log(path, problems)
    n = 0
    while batch := list(itertools.islice(frames, max(1, chunk // 32))):
        n += len(batch)
        steps.fast_frames(n)
        yield frame_arrays(batch)


def _replay_file(
    session: DiagnosisSession,
    new_session: Callable[[], DiagnosisSession],
    path: Path,
    progress: ReplayProgress | None,
    chunk: int = READ_CHUNK,
) -> ReplayResult:
    """THE replay of a log file, streamed: the fast path piece by piece while the log is
    clean; once it is not, frame by frame from the start on a ``new_session``, as the live
    service would (memory constant in the log's length either way)."""
    started = time.perf_counter()
    steps = _Steps(progress, path.stat().st_size)
    if session.adapter is None:  # vendor frames are translated frame by frame
        problems = LogProblems()
        result = _run_stream(session, _log_chunks(path, problems, steps, chunk), started)
        if result is not None:
            steps.done()
            result.problems = problems
            return result
        session = new_session()
    problems = LogProblems()
    counted = _counted(frames_from_log(path, problems), steps.frames)
    result = _run_frames(session, counted, None, 4096, started)
    steps.done()
    result.problems = problems
    return result


def _counted(frames: Iterable[Frame], tick: Callable[[int], None]) -> Iterator[Frame]:
    """``frames``, calling ``tick`` with the count every 4096 frames."""
    for n, frame in enumerate(frames, 1):
        if n % 4096 == 0:
            tick(n)
        yield frame


def replay_log(
    path: str | Path,
    files: SessionFiles,
    *,
    progress: ReplayProgress | None = None,
    record: bool = True,
    chunk: int = READ_CHUNK,
) -> ReplayResult:
    """Replay the log file ``path`` through a session built from ``files``: the one entry
    point of ``pywinch replay`` and ``plot``. Memory is constant in the log's length, but
    for the windows kept with ``record`` (every decision window, for the plots: some 200 MB
    an hour of log); without them ``residual_summary`` reads the same maxima off the
    windows as they pass. ``chunk``: the bytes read at a time (tests split logs with small
    ones). A :class:`~pywinch.errors.UsageError` names what is wrong with the options, the
    files or the log (including a log without winch sensor frames)."""
    if not getattr(files, "time_scale", 1.0) > 0:
        raise UsageError("--time-scale must be > 0")

    def new_session() -> DiagnosisSession:
        session, _ = build_session(files, record=record)
        session.diag.window_sink = WindowMaxima()
        return session

    session = new_session()
    log = check_log_path(path)
    try:
        result = _replay_file(session, new_session, log, progress, chunk)
    except OSError as exc:
        raise UsageError(f"{path}: {exc.strerror or exc}") from None
    if result.samples == 0:
        raise UsageError(f"{path}: no winch sensor frames in this log")
    return result
