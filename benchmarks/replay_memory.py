"""Memory and speed of the streaming ``pywinch replay`` on long logs (issue 15).

``measure_replay_memory`` replays logs of growing length (the first 1/8, 1/4, 1/2 and all of
a long healthy log: prefixes of a clean log are clean logs) in a fresh process each and
reports the replay's maximum resident set size and frames/s, so a reader sees memory flat in
the log's length; with ``peer=True`` it also times ``cantools decode --single-line`` on the
whole log (the technician's reference tool). The log is simulated with ``pywinch simulate``
(niced) unless one is given.

Usage: .venv/bin/python benchmarks/replay_memory.py [--seconds 3600] [--log FILE] [--peer]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from pywinch.dbc import default_dbc_path


def _child(cmd: list[str], stdin: Path | None = None) -> tuple[float, float, int]:
    """Run ``cmd`` in a fresh process (output to /dev/null): wall seconds, its maximum
    resident set size [MB] (measured with a wait4 on that process alone), exit status."""
    start = time.perf_counter()
    with stdin.open("rb") if stdin else open(os.devnull, "rb") as src:
        proc = subprocess.Popen(cmd, stdin=src, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    if proc.stderr is not None:
        proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    return wall, usage.ru_maxrss / 1024.0, proc.returncode


def _prefix(log: Path, fraction: float, out: Path) -> int:
    """The first ``fraction`` of ``log``'s lines into ``out``; the number of lines."""
    total = log.stat().st_size
    with log.open("rb") as src, out.open("wb") as dst:
        left = int(total * fraction)
        while left > 0:
            block = src.read(min(left, 1 << 24))
            if not block:
                break
            left -= len(block)
            dst.write(block)
        dst.write(src.readline())  # to the end of the line
    return _lines(out)


def measure_replay_memory(
    log: Path, fractions: tuple[float, ...] = (0.125, 0.25, 0.5, 1.0), peer: bool = False
) -> list[dict[str, Any]]:
    """Max RSS and frames/s of ``pywinch replay`` on prefixes of ``log`` (and of
    ``cantools decode`` on the whole log with ``peer``): one record per run."""
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(dir=log.parent) as tmp:
        for fraction in fractions:
            part = log if fraction >= 1.0 else Path(tmp) / f"part-{fraction:g}.log"
            lines = _prefix(log, fraction, part) if part != log else _lines(log)
            cmd = [sys.executable, "-m", "pywinch", "replay", str(part)]
            wall, rss, code = _child(["nice", "-n", "10", *cmd])
            rows.append(
                {"run": f"pywinch replay ({fraction:g} of the log)", "frames": lines,
                 "bytes": part.stat().st_size, "wall_s": wall, "max_rss_mb": rss,
                 "frames_per_s": lines / wall, "status": code}
            )  # fmt: skip
            if part != log:
                part.unlink()
    if peer:
        cmd = [sys.executable, "-m", "cantools", "decode", "--single-line", str(default_dbc_path())]
        wall, rss, code = _child(["nice", "-n", "10", *cmd], stdin=log)
        lines = rows[-1]["frames"]
        rows.append({"run": "cantools decode --single-line (peer)", "frames": lines,
                     "bytes": log.stat().st_size, "wall_s": wall, "max_rss_mb": rss,
                     "frames_per_s": lines / wall, "status": code})  # fmt: skip
    return rows


def _lines(log: Path) -> int:
    with log.open("rb") as f:
        return sum(block.count(b"\n") for block in iter(lambda: f.read(1 << 24), b""))


def main() -> int:
    """Simulate (or take) the log, measure, print a table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3600.0, help="plant seconds (default 1 h)")
    ap.add_argument("--log", type=Path, default=None, help="a long healthy log already made")
    ap.add_argument("--peer", action="store_true", help="also time cantools decode")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        log = args.log
        if log is None:
            log = Path(tmp) / "long.log"
            scenario = Path(tmp) / "long.toml"
            scenario.write_text(
                f'name = "long"\nduration = {args.seconds}\nseed = 77\n'
                '[profile]\nkind = "repeated_cycles"\n'
            )
            subprocess.run(
                ["nice", "-n", "10", sys.executable, "-m", "pywinch", "simulate", str(scenario),
                 "-o", str(log), "--force"],
                check=True, stdout=subprocess.DEVNULL,
            )  # fmt: skip
        rows = measure_replay_memory(log, peer=args.peer)
    print(f"{'run':<40} {'frames':>12} {'MB':>7} {'wall s':>8} {'max RSS MB':>11} {'frames/s':>12}")
    for r in rows:
        print(f"{r['run']:<40} {r['frames']:>12,} {r['bytes'] / 1e6:>7.0f} {r['wall_s']:>8.1f} "
              f"{r['max_rss_mb']:>11.0f} {r['frames_per_s']:>12,.0f}")  # fmt: skip
    if args.peer:
        replay, peer = rows[-2], rows[-1]
        print(f"replay / cantools decode: {peer['wall_s'] / replay['wall_s']:.1f}x")
    return 0 if all(r["status"] in (0, 1) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
