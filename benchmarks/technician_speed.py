"""Technician tools on a long log: `pywinch decode`, `replay` and start-up against `cantools`.

A healthy log of ``--seconds`` of plant time (default one hour, about 22 million frames and
800 MB of candump -L text) is simulated once (or given with ``--log``); then, in the same
run and on the same file, each command is timed as a technician runs it (a subprocess,
output to /dev/null, start-up included):

- ``python -m cantools decode --single-line dbc/winch.dbc < log`` (the peer);
- ``pywinch decode log`` (every frame decoded and printed, problems counted);
- ``pywinch replay log`` (the whole diagnosis: residuals, CUSUM, isolation, timeline);

with each one's wall time, CPU time and largest resident memory (``wait4``'s ru_maxrss of
that child). Start-up, hyperfine-like (one warm-up run, then the median of ``--repeat``
runs): ``pywinch --help``, ``pywinch decode`` and ``pywinch replay`` of the log's first 100
lines, against ``cantools --help`` and ``cantools decode`` of the same 100 lines.

Goals (issue 15): decode >= 2x cantools decode; replay >= 20x; start-up <= 0.3 s;
replay's max RSS <= 300 MB.

Usage: .venv/bin/python benchmarks/technician_speed.py [--seconds 3600] [--log FILE]
       [--keep DIR] [--repeat 10] [--skip-peer] [--startup-only]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from pywinch.dbc import default_dbc_path


@dataclass(frozen=True)
class Run:
    """One command's run: wall and CPU seconds, largest resident memory, exit status."""

    wall: float
    cpu: float
    rss_mib: float
    status: int


def _run(cmd: list[str], stdin: Path | None = None) -> Run:
    """Run ``cmd`` (output to /dev/null) and measure it with wait4 (this child only)."""
    with stdin.open("rb") if stdin else open(os.devnull, "rb") as src:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdin=src, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)  # fmt: skip
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    return Run(wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, proc.returncode)


def _startup(cmd: list[str], repeat: int, stdin: Path | None = None) -> tuple[float, float, float]:
    """(median wall, min wall, median CPU) of ``repeat`` runs after one warm-up run."""
    _run(cmd, stdin)
    runs = [_run(cmd, stdin) for _ in range(repeat)]
    walls = [r.wall for r in runs]
    return statistics.median(walls), min(walls), statistics.median(r.cpu for r in runs)


def _simulate(where: Path, seconds: float) -> Path:
    log = where / "long.log"
    scenario = where / "long.toml"
    scenario.write_text(
        f'name = "long"\nduration = {seconds}\nseed = 77\n[profile]\nkind = "repeated_cycles"\n'
    )
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "pywinch", "simulate", str(scenario), "-o", str(log), "--force"],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    print(f"simulated and written in {time.perf_counter() - t0:.0f} s")
    return log


def main() -> int:
    """Simulate (or take) the log, time the commands and their start-up, print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3600.0, help="plant seconds (default 1 h)")
    ap.add_argument("--log", type=Path, default=None, help="use this log, simulate none")
    ap.add_argument("--keep", type=Path, default=None, help="keep the log in this directory")
    ap.add_argument("--repeat", type=int, default=10, help="start-up runs (default 10)")
    ap.add_argument("--skip-peer", action="store_true", help="no cantools decode of the log")
    ap.add_argument("--startup-only", action="store_true", help="only the start-up figures")
    args = ap.parse_args()
    py = sys.executable
    dbc = str(default_dbc_path())
    print(f"load average at the start: {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        where = args.keep if args.keep is not None else Path(tmp)
        where.mkdir(parents=True, exist_ok=True)
        log = args.log if args.log is not None else _simulate(where, args.seconds)
        with log.open("rb") as fh:
            head = [next(fh) for _ in range(100)]
            lines = 100 + sum(1 for _ in fh)
        tiny = Path(tmp) / "tiny.log"
        tiny.write_bytes(b"".join(head))
        size = log.stat().st_size
        print(f"log {log}: {lines:,} frames, {size / 1e6:.0f} MB")

        print(f"start-up (median of {args.repeat} runs after a warm-up; min; median CPU):")
        startup = {
            "cantools --help": ([py, "-m", "cantools", "--help"], None),
            "cantools decode (100 lines)": ([py, "-m", "cantools", "decode", "--single-line",
                                             dbc], tiny),
            "pywinch --help": ([py, "-m", "pywinch", "--help"], None),
            "pywinch decode (100 lines)": ([py, "-m", "pywinch", "decode", str(tiny)], None),
            "pywinch replay (100 lines)": ([py, "-m", "pywinch", "replay", str(tiny)], None),
        }  # fmt: skip
        for name, (cmd, stdin) in startup.items():
            med, low, cpu = _startup(cmd, args.repeat, stdin)
            print(f"  {name:<30} {med:6.3f} s  (min {low:.3f} s, CPU {cpu:.3f} s)")

        if args.startup_only:
            return 0
        runs = {
            "cantools decode (peer)": ([py, "-m", "cantools", "decode", "--single-line", dbc],
                                       log),
            "pywinch decode": ([py, "-m", "pywinch", "decode", str(log)], None),
            "pywinch replay": ([py, "-m", "pywinch", "replay", str(log)], None),
        }  # fmt: skip
        if args.skip_peer:
            del runs["cantools decode (peer)"]
        print(f"the whole log ({lines:,} frames):")
        results: dict[str, Run] = {}
        for name, (cmd, stdin) in runs.items():
            r = _run(cmd, stdin)
            if r.status not in (0, 1):
                print(f"{name}: exit status {r.status}")
                return 1
            results[name] = r
            print(f"  {name:<24} {r.wall:8.1f} s  {lines / r.wall:>12,.0f} frames/s  "
                  f"CPU {r.cpu:7.1f} s  max RSS {r.rss_mib:6.0f} MiB")  # fmt: skip
    peer = results.get("cantools decode (peer)")
    if peer is not None:
        for name, goal in (("pywinch decode", 2), ("pywinch replay", 20)):
            r = results[name]
            print(f"ratio {name[8:]} / cantools decode: {peer.wall / r.wall:.2f}x wall, "
                  f"{peer.cpu / r.cpu:.2f}x CPU (goal >= {goal}x)")  # fmt: skip
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
