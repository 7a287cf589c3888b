"""``pywinch replay``: the diagnosis offline over a candump/ASC/BLF log.

The same pipeline as ``pywinch diagnose`` (frame timestamps are the clock), printing the
alarm timeline (plant time of detection, residuals, candidate faults), the fault injections
found in the log, and a summary per residual.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
from typing import Any

from pywinch.cli._common import number, print_json_record
from pywinch.cli._diagnosis import add_design_arguments, print_not_computed
from pywinch.contract import Signal
from pywinch.diagnosis.alarms import AlarmEvent
from pywinch.diagnosis.replay import ReplayResult, replay_log

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "replay",
        help="run the diagnosis offline over a CAN log and print the alarm timeline",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("log", help="candump (-L or default format), .asc or .blf log")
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
        self._shown = -1

    def __call__(self, fraction: float, what: str) -> None:
        permille = int(1000 * min(1.0, max(0.0, fraction)))
        if permille == self._shown:
            return
        self._shown = permille
        bar = "#" * (permille // 25)
        sys.stderr.write(f"\r[{bar:<40}] {permille / 10:5.1f} %  {what:<24}")
        sys.stderr.flush()


def _progress_bar(log: str) -> _ProgressBar | None:
    """A bar only on a terminal, and for long logs (5 MB, some 150,000 frames)."""
    if not sys.stderr.isatty():
        return None
    try:
        size = os.path.getsize(log)
    except OSError:
        return None  # the replay says what is wrong with the file
    return _ProgressBar() if size >= 5_000_000 else None


def _replay(args: argparse.Namespace) -> ReplayResult:
    bar = _progress_bar(args.log)
    try:
        return replay_log(args.log, args, progress=bar)
    finally:
        if bar is not None:
            sys.stderr.write("\n")


def run(args: argparse.Namespace) -> int:
    """Replay and print; exit status 1 when an alarm was raised, 0 when none."""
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
