"""``pywinch replay``: the diagnosis offline over a candump/ASC/BLF log, or a fleet's logs.

The same pipeline as ``pywinch diagnose`` (frame timestamps are the clock), printing the
alarm timeline (plant time of detection, residuals, candidate faults), the fault injections
found in the log, and a summary per residual. The log is streamed: memory stays the same
whatever its length (.gz, ASC and BLF logs too).

Several logs, a directory or a glob pattern replay at once on a local process pool (--jobs)
or a Dask cluster (--scheduler), printing one line per log (alarms, isolation, frames lost
and invalid, healthy/faulty/error) and the fleet's summary. Exit status of a fleet: 0 every
log healthy, 1 an alarm in some log, 2 some log could not be replayed, 3 both.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from pywinch.cli._common import number, print_json_record
from pywinch.cli._diagnosis import add_design_arguments, print_not_computed
from pywinch.contract import Signal
from pywinch.diagnosis.alarms import AlarmEvent
from pywinch.diagnosis.replay import ReplayResult, replay_log
from pywinch.fleet import (
    FleetOptions,
    FleetSummary,
    LogSummary,
    expand_logs,
    fleet_exit_status,
    fleet_summary,
    replay_fleet,
    size_of,
)

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "replay",
        help="run the diagnosis offline over a CAN log and print the alarm timeline",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "log", nargs="+",
        help="candump (-L or default format, also .gz), .asc or .blf log; several logs, a "
        "directory or a glob pattern ('logs/**/*.log'): a fleet's logs, one line each",
    )  # fmt: skip
    add_design_arguments(parser)
    parser.add_argument(
        "--time-scale",
        type=number("--time-scale", above=0),
        default=1.0,
        metavar="X",
        help="the log was recorded from a virtual winch run at X times real time "
        "(winch-plant --time-scale X); stretches the sensor timeouts",
    )
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument(
        "--jobs", type=number("--jobs", at_least=1, integer=True), default=None, metavar="N",
        help="a fleet's logs on N worker processes (default: one per core)",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="a fleet's logs on a Dask distributed cluster (e.g. tcp://host:8786)",
    )  # fmt: skip
    parser.add_argument(
        "--progress", action="store_true",
        help="show the progress on standard error even when it is not a terminal",
    )  # fmt: skip
    parser.set_defaults(func=run)


def _event_record(ev: AlarmEvent, faults: tuple[str, ...]) -> dict[str, Any]:
    return {
        "type": "alarm",
        "time": round(ev.time, 6),
        "event": ev.kind,
        "residuals": list(ev.residuals),
        "isolation": ev.isolation.outcome_name,
        "candidates": list(ev.isolation.candidates),
        "candidate_mask": ev.isolation.mask(faults),
        "sensors": list(ev.sensors),
        **ev.isolation.ranking_record(),
    }


class _ProgressBar:
    """A one-line progress bar on standard error (the replay says how far it is)."""

    def __init__(self) -> None:
        self._shown = (-1, "")

    def __call__(self, fraction: float, what: str) -> None:
        permille = int(1000 * min(1.0, max(0.0, fraction)))
        if (permille, what) == self._shown:
            return
        self._shown = (permille, what)
        bar = "#" * (permille // 25)
        sys.stderr.write(f"\r[{bar:<40}] {permille / 10:5.1f} %  {what:<24}")
        sys.stderr.flush()


def _progress_bar(log: str, forced: bool = False) -> _ProgressBar | None:
    """A bar only on a terminal, and for long logs (5 MB, some 150,000 frames); always
    with ``forced`` (--progress)."""
    if forced:
        return _ProgressBar()
    if not sys.stderr.isatty():
        return None
    try:
        size = os.path.getsize(log)
    except OSError:
        return None  # the replay says what is wrong with the file
    return _ProgressBar() if size >= 5_000_000 else None


def _replay(args: argparse.Namespace) -> ReplayResult:
    bar = _progress_bar(args.log, args.progress)
    try:
        return replay_log(args.log, args, progress=bar, record=False)
    finally:
        if bar is not None:
            sys.stderr.write("\n")


def _is_fleet(logs: list[str]) -> bool:
    """Several logs, a directory or a glob pattern: the fleet's table."""
    if len(logs) != 1:
        return True
    p = Path(logs[0])
    return p.is_dir() or (not p.exists() and any(c in logs[0] for c in "*?["))


def run(args: argparse.Namespace) -> int:
    """Replay and print; exit status 1 when an alarm was raised, 0 when none (a fleet:
    :func:`pywinch.fleet.fleet_exit_status`)."""
    if _is_fleet(args.log):
        return run_fleet(args)
    args.log = args.log[0]
    result = _replay(args)
    print_not_computed("replay", result.session)
    faults = result.session.diag.design.faults
    raised = [e for e in result.events if e.kind == "raised"]
    rel = result.plant_time
    if args.json:
        for t, sig in result.injections:
            record = {"type": "injection", "time": round(rel(t), 6)}
            print_json_record(record | {k: str(v) for k, v in sig.items()})
        for ev in result.events:
            print_json_record(_event_record(ev, faults) | {"time": round(rel(ev.time), 6)})
        for r in result.residuals:
            print_json_record({"type": "residual", **result.residual_summary(r)})
        print_json_record(result.summary())
        return 1 if raised else 0
    out = sys.stdout
    out.write(
        f"log {args.log}: {result.frames} frames, {result.samples} samples "
        f"({result.samples * result.sample_time:.1f} s), "
        f"{result.frames / max(result.wall_time, 1e-9):,.0f} frames/s\n"
    )
    if result.time_offset:
        start = datetime.datetime.fromtimestamp(result.time_offset, datetime.UTC)
        out.write(
            "times are plant seconds from the log's first frame "
            f"({start.isoformat(timespec='seconds')})\n"
        )
    if result.injections:
        out.write("fault injections in the log:\n")
        for t, sig in result.injections:
            out.write(
                f"  {rel(t):9.3f} s  {sig.get(Signal.fi_fault)} {sig.get(Signal.fi_mode)} "
                f"{float(sig.get(Signal.fi_value, 0)):g} ({sig.get(Signal.fi_shape)})\n"
            )
    out.write("alarm timeline:\n")
    if not result.events:
        out.write("  (no alarm)\n")
    for ev in result.events:
        what = ", ".join(ev.isolation.candidates) or "-"
        extra = f"  sensors {', '.join(ev.sensors)}" if ev.sensors else ""
        if ev.isolation.leading is not None:
            extra += f"  {ev.isolation.ranking_text()}"
        out.write(
            f"  {rel(ev.time):9.3f} s  {ev.kind:<15} "
            f"residuals {','.join(ev.residuals) or '-':<18} "
            f"{ev.isolation.outcome_name:<12} candidates {what}{extra}\n"
        )
    out.write("residuals:\n")
    out.write(f"  {'name':<5} {'fired at':>9} {'max|z|':>8} {'max CUSUM/h':>11}  faults it sees\n")
    for r in result.residuals:
        s = result.residual_summary(r)
        fired = f"{s['fired_at']:.3f}" if s["fired_at"] is not None else "-"
        out.write(
            f"  {r:<5} {fired:>9} {s['max_abs_z']:8.2f} {s['max_cusum_ratio']:11.2f}  "
            f"{','.join(s['faults'])}\n"
        )
    st = result.stats
    p = result.problems
    out.write(
        f"frames lost {st.lost}, invalid {st.invalid}, late {st.late}; log lines malformed "
        f"{p.malformed}, error frames {p.error_frames}\n"
    )
    backwards = p.backwards_note()
    if backwards is not None:
        out.write(f"log: {backwards}\n")
    final = result.isolation()
    out.write(
        f"result: {final.outcome_name}"
        + (f" -> {', '.join(final.candidates)}" if final.candidates else "")
        + "\n"
    )
    return 1 if raised else 0


# ---- a fleet's logs ---------------------------------------------------------------------


class _FleetProgress:
    """On standard error: a line per log as it finishes, under it the batch's bar (logs
    done, bytes of logs done of all)."""

    def __init__(self, total_logs: int, total_bytes: int, out: TextIO) -> None:
        self.total_logs = total_logs
        self.total_bytes = max(1, total_bytes)
        self.logs = 0
        self.bytes = 0
        self.out = out
        self._bar()

    def _bar(self) -> None:
        fraction = self.bytes / self.total_bytes if self.logs < self.total_logs else 1.0
        bar = "#" * int(40 * fraction)
        self.out.write(f"\r[{bar:<40}] {100 * fraction:5.1f} %  {self.logs}/{self.total_logs} logs")
        self.out.flush()

    def __call__(self, row: LogSummary) -> None:
        self.logs += 1
        self.bytes += row.size
        self.out.write("\r\033[K" + f"  {_outcome(row):<10} {row.log}\n")
        self._bar()

    def close(self) -> None:
        self.out.write("\n")
        self.out.flush()


def _outcome(row: LogSummary) -> str:
    return f"{row.status} ({row.alarms})" if row.status == "faulty" else row.status


def _print_table(rows: list[LogSummary], out: TextIO) -> None:
    width = max(12, *(len(r.log) for r in rows))
    out.write(
        f"{'log':<{width}}  {'status':<8} {'frames':>11} {'alarms':>6}  {'isolation':<12} "
        f"{'candidates':<14} {'lost':>6} {'invalid':>7} {'malformed':>9}\n"
    )
    for r in rows:
        if r.status == "error":
            out.write(f"{r.log:<{width}}  {'error':<8} {r.error}\n")
            continue
        out.write(
            f"{r.log:<{width}}  {r.status:<8} {r.frames:>11,} {r.alarms:>6}  "
            f"{r.isolation:<12} {','.join(r.candidates) or '-':<14} {r.frames_lost:>6} "
            f"{r.frames_invalid:>7} {r.malformed_lines:>9}\n"
        )


def _print_fleet(fleet: FleetSummary, workers: str, out: TextIO) -> None:
    out.write(
        f"fleet: {fleet.logs} logs: {fleet.healthy} healthy, {fleet.faulty} faulty, "
        f"{fleet.errors} not replayed; {fleet.alarms} alarms; {fleet.frames:,} frames "
        f"({fleet.seconds:.1f} s of plant time), lost {fleet.frames_lost}, invalid "
        f"{fleet.frames_invalid}; {fleet.wall_time:.1f} s on {workers}\n"
    )
    if fleet.isolations:
        found = ", ".join(f"{c}: {n}" for c, n in fleet.isolations.items())
        out.write(f"faulty logs by candidates: {found}\n")


def run_fleet(args: argparse.Namespace) -> int:
    """Replay every log named; print the table (or JSON) and the fleet's summary. Exit
    status: 0 all healthy, 1 an alarm in some log, 2 a log not replayed, 3 both."""
    logs = expand_logs(args.log)
    show = args.progress or sys.stderr.isatty()
    progress = None
    if show:
        progress = _FleetProgress(len(logs), sum(size_of(p) for p in logs), sys.stderr)
    started = time.perf_counter()
    try:
        rows = replay_fleet(
            logs, FleetOptions.of(args), jobs=args.jobs, scheduler=args.scheduler,
            on_done=progress,
        )  # fmt: skip
    finally:
        if progress is not None:
            progress.close()
    fleet = fleet_summary(rows, time.perf_counter() - started)
    if args.json:
        for r in rows:
            print_json_record(r.record())
        print_json_record(fleet.record())
    else:
        _print_table(rows, sys.stdout)
        where = f"the cluster {args.scheduler}" if args.scheduler else _workers(args, len(logs))
        _print_fleet(fleet, where, sys.stdout)
    return fleet_exit_status(rows)


def _workers(args: argparse.Namespace, logs: int) -> str:
    n = min(args.jobs or os.cpu_count() or 1, max(1, logs))
    return f"{n} local worker{'s' if n != 1 else ''}"
