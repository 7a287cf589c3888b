"""A fleet's logs replayed at once: ``pywinch replay LOG... | DIR | GLOB --jobs N``.

Every log is one job of :mod:`pywinch.executor` (the layer ``pywinch campaign`` runs on: a
local process pool, or a Dask cluster with ``scheduler``): :func:`replay_one` streams it
through :func:`pywinch.diagnosis.replay.replay_log` (memory constant in its length) and
returns a small :class:`LogSummary`. A log that cannot be replayed (truncated, not a log at
all, unreadable, no winch frames) is a summary with its ``error``; the others finish.
:func:`fleet_summary` adds the rows up. The rows come back in the order the logs were named,
whatever the backend and the number of workers.
"""

from __future__ import annotations

import glob
import os
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pywinch.errors import Error, UsageError
from pywinch.executor import make_executor

__all__ = [
    "FleetOptions",
    "LogJob",
    "LogSummary",
    "expand_logs",
    "fleet_exit_status",
    "fleet_summary",
    "replay_fleet",
    "replay_one",
    "size_of",
]

_GLOB_CHARS = frozenset("*?[")


@dataclass
class FleetOptions:
    """What every log's session is built from (a picklable :class:`SessionFiles`)."""

    dbc: str | None = None
    design: str | None = None
    calibration: str | None = None
    config: str | None = None
    time_scale: float = 1.0

    @classmethod
    def of(cls, args: Any) -> FleetOptions:
        """The options of parsed command-line arguments (missing ones: the defaults)."""
        return cls(
            getattr(args, "dbc", None),
            getattr(args, "design", None),
            getattr(args, "calibration", None),
            getattr(args, "config", None),
            float(getattr(args, "time_scale", 1.0)),
        )


@dataclass(frozen=True)
class LogJob:
    """One log to replay, with the options (the executor's item)."""

    path: str
    options: FleetOptions
    size: int = 0


@dataclass(frozen=True)
class LogSummary:
    """What a log's replay found: ``status`` is ``healthy`` (no alarm raised), ``faulty``
    (an alarm raised) or ``error`` (the log could not be replayed: ``error`` says why)."""

    log: str
    status: str
    frames: int = 0
    samples: int = 0
    seconds: float = 0.0  # plant seconds of samples
    alarms: int = 0
    isolation: str = ""
    candidates: tuple[str, ...] = ()
    frames_lost: int = 0
    frames_invalid: int = 0
    malformed_lines: int = 0
    fast: bool = False
    wall_time: float = 0.0
    error: str = ""
    size: int = 0

    def record(self) -> dict[str, Any]:
        """The JSON record (``pywinch replay --json`` of several logs)."""
        rec = {"type": "log", **asdict(self)}
        rec["candidates"] = list(self.candidates)
        return rec


def replay_one(job: LogJob) -> LogSummary:
    """Replay one log (a job of the executor: runs in a worker process)."""
    from pywinch.diagnosis.replay import replay_log

    started = time.perf_counter()
    try:
        result = replay_log(job.path, job.options, record=False)
    except Error as exc:
        return LogSummary(job.path, "error", error=str(exc), size=job.size,
                          wall_time=time.perf_counter() - started)  # fmt: skip
    summary = result.summary()
    return LogSummary(
        log=job.path,
        status="faulty" if summary["alarms"] else "healthy",
        frames=result.frames,
        samples=result.samples,
        seconds=result.samples * result.sample_time,
        alarms=summary["alarms"],
        isolation=summary["isolation"],
        candidates=tuple(summary["candidates"]),
        frames_lost=summary["frames_lost"],
        frames_invalid=summary["frames_invalid"],
        malformed_lines=summary["malformed_lines"],
        fast=result.fast,
        wall_time=time.perf_counter() - started,
        size=job.size,
    )


def expand_logs(specs: Iterable[str]) -> list[Path]:
    """The log files named by ``specs``: files as named (a missing one stays, for its job
    to report), every file under a directory (sorted, hidden ones left out), and the files
    a glob pattern matches (``**`` recursive). A :class:`UsageError` for a pattern or a
    directory that names no file."""
    out: list[Path] = []
    for spec in specs:
        p = Path(spec)
        if p.is_dir():
            found = sorted(
                f for f in p.rglob("*")
                if f.is_file() and not any(s.startswith(".") for s in f.relative_to(p).parts)
            )  # fmt: skip
            if not found:
                raise UsageError(f"{spec}: a directory without log files")
            out += found
        elif not p.exists() and _GLOB_CHARS & set(spec):
            matched = sorted(Path(m) for m in glob.glob(spec, recursive=True))
            files = [m for m in matched if m.is_file()]
            if not files:
                raise UsageError(f"{spec}: no file matches")
            out += files
        else:
            out.append(p)
    seen: set[Path] = set()
    return [p for p in out if not (p in seen or seen.add(p))]  # type: ignore[func-returns-value]


def size_of(path: Path) -> int:
    """The size of a file in bytes (0: it cannot be read)."""
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


def replay_fleet(
    logs: Sequence[Path],
    options: FleetOptions,
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    on_done: Callable[[LogSummary], None] | None = None,
) -> list[LogSummary]:
    """Replay ``logs`` on the executor (``jobs`` local processes, or the Dask cluster at
    ``scheduler``); the summaries in the order of ``logs``. ``on_done`` gets each one as
    it completes (the progress display). A job whose worker fails outright (killed, out of
    memory) is an ``error`` row with the executor's one line."""
    items = [LogJob(str(p), options, size_of(p)) for p in logs]
    rows: dict[int, LogSummary] = {}
    with make_executor(jobs=min(jobs or os.cpu_count() or 1, max(1, len(items))),
                       scheduler=scheduler) as ex:  # fmt: skip
        for out in ex.map_unordered(replay_one, items):
            item = items[out.index]
            row = (
                out.value
                if out.ok and out.value is not None
                else LogSummary(item.path, "error", error=out.error, size=item.size)
            )
            rows[out.index] = row
            if on_done is not None:
                on_done(row)
    return [rows[k] for k in range(len(items))]


@dataclass
class FleetSummary:
    """The fleet's logs added up."""

    logs: int = 0
    healthy: int = 0
    faulty: int = 0
    errors: int = 0
    alarms: int = 0
    frames: int = 0
    seconds: float = 0.0
    frames_lost: int = 0
    frames_invalid: int = 0
    isolations: dict[str, int] = field(default_factory=dict)  # leading candidate -> logs
    wall_time: float = 0.0

    def record(self) -> dict[str, Any]:
        """The JSON record."""
        return {"type": "fleet", **asdict(self)}


def fleet_summary(rows: Sequence[LogSummary], wall_time: float = 0.0) -> FleetSummary:
    """The rows added up; ``isolations`` counts the faulty logs by their candidates."""
    status = Counter(r.status for r in rows)
    isolations = Counter(
        ",".join(r.candidates) or r.isolation or "-" for r in rows if r.status == "faulty"
    )
    return FleetSummary(
        logs=len(rows),
        healthy=status["healthy"],
        faulty=status["faulty"],
        errors=status["error"],
        alarms=sum(r.alarms for r in rows),
        frames=sum(r.frames for r in rows),
        seconds=sum(r.seconds for r in rows),
        frames_lost=sum(r.frames_lost for r in rows),
        frames_invalid=sum(r.frames_invalid for r in rows),
        isolations=dict(sorted(isolations.items())),
        wall_time=wall_time,
    )


def fleet_exit_status(rows: Sequence[LogSummary]) -> int:
    """0: every log healthy; +1: an alarm raised in some log; +2: some log could not be
    replayed (so 3: both)."""
    alarm = any(r.status == "faulty" for r in rows)
    error = any(r.status == "error" for r in rows)
    return (1 if alarm else 0) | (2 if error else 0)
